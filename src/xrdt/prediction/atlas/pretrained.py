"""The ATLAS run shipped in the package (`docs/atlas_model.md`): a d = 64 model with every
stream, trained on synthetic sessions with a robot in them, with its closed-loop Σ_h(t).
`xrdt bench --predictor atlas`, `xrdt demo`, `xrdt calibrate` and `xrdt serve` use it when no
`--atlas-run` is given; `make atlas-model` rebuilds it (`scripts/atlas-model`)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

PRETRAINED = Path(__file__).parent / "pretrained"
RECIPE = "recipe.json"  # how it was made: the commands, data seed and git commit


def pretrained_run() -> Path:
    """The shipped run folder; FileNotFoundError naming `make atlas-model` when the package was
    installed without it."""
    if not (PRETRAINED / "model.safetensors").is_file():
        raise FileNotFoundError(
            f"the pretrained ATLAS run is not installed ({PRETRAINED}): build it with "
            "`make atlas-model`, or give a run of your own with --atlas-run"
        )
    return PRETRAINED


def recipe() -> dict[str, Any]:
    """The shipped run's recipe.json (empty when absent)."""
    path = PRETRAINED / RECIPE
    return json.loads(path.read_text()) if path.is_file() else {}


def install(run: str | Path, recipe: dict[str, Any], dest: Path = PRETRAINED) -> Path:
    """Copy a trained run (with its closed-loop Σ_h(t)) into `dest` as the shipped model: the
    files the planner loads, its metrics, `recipe` as recipe.json, and a manifest without the
    trainer's absolute data path. Returns dest."""
    import shutil

    from xrdt.prediction.atlas.run import (
        CLOSED_LOOP_FILE,
        load_run,
        required_files,
        write_manifest,
    )

    src = Path(run)
    r = load_run(src)  # checks the files against the run's manifest
    if r.sigma_closed_loop is None:
        raise FileNotFoundError(f"{src} has no {CLOSED_LOOP_FILE}: run `xrdt sigma --run {src}`")
    dest.mkdir(parents=True, exist_ok=True)
    for old in dest.iterdir():
        if old.is_file():
            old.unlink()
    names = (*required_files(r.config.model.use_scene), CLOSED_LOOP_FILE, "metrics.json")
    for name in names:
        shutil.copy2(src / name, dest / name)
    (dest / RECIPE).write_text(json.dumps(recipe, indent=1))
    write_manifest(dest, r.config.model.use_scene, {"data": r.data.get("data", "sessions")})
    load_run(dest)  # the copy loads and matches its new manifest
    return dest


if __name__ == "__main__":  # scripts/atlas-model: python -m ... RUN RECIPE_JSON
    import sys

    run_dir, recipe_json = sys.argv[1], sys.argv[2]
    print(install(run_dir, json.loads(Path(recipe_json).read_text())))
