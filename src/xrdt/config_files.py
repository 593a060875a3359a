"""One way to read a configuration file into a pydantic model, for every config of the project
(planner, scenario, ATLAS training).

YAML (`.yaml`/`.yml`), TOML (`.toml`) or JSON (`.json`); a validation error becomes a ValueError
that names the file and every offending field by its dotted path (`risk.sigma: ...`).
"""

from __future__ import annotations

import json
import tomllib
from pathlib import Path
from typing import Any, TypeVar

import yaml
from pydantic import BaseModel, ValidationError

M = TypeVar("M", bound=BaseModel)


def read_mapping(path: str | Path, what: str = "config file") -> dict[str, Any]:
    """The top-level mapping of a YAML, TOML or JSON file; errors name the file."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{what} not found: {path}")
    text = path.read_text()
    try:
        if path.suffix in (".yaml", ".yml"):
            data: Any = yaml.safe_load(text) or {}
        elif path.suffix == ".toml":
            data = tomllib.loads(text)
        elif path.suffix == ".json":
            data = json.loads(text)
        else:
            raise ValueError(f"{what} must be .yaml, .yml, .toml or .json, got {path.name}")
    except (yaml.YAMLError, tomllib.TOMLDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"cannot parse {what} {path}: {exc}") from exc
    if not isinstance(data, dict):
        raise ValueError(f"{what} {path} must hold a mapping of settings")
    return data


def validation_message(path: str | Path, exc: ValidationError, what: str = "config file") -> str:
    """'invalid <what> <path>: field.path: message; ...'."""
    parts = []
    for err in exc.errors():
        loc = ".".join(str(p) for p in err["loc"]) or "(top level)"
        parts.append(f"{loc}: {err['msg']}")
    return f"invalid {what} {path}: " + "; ".join(parts)


def validate(model: type[M], data: dict[str, Any], path: str | Path, what: str) -> M:
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        raise ValueError(validation_message(path, exc, what)) from exc


def load_config(
    path: str | Path, model: type[M], *, what: str = "config file", section: str | None = None
) -> M:
    """`model` from a file; `section`: read that table of the file when present (e.g. a
    `planner:` block inside an experiment file)."""
    data = read_mapping(path, what)
    if section is not None and isinstance(data.get(section), dict):
        data = data[section]
    return validate(model, data, path, what)
