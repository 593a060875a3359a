"""The registries the command line lists: lazy entries known by name without importing their
modules, resolved on first use; `xrdt --help` and `--version` import no torch."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from xrdt import catalog
from xrdt.registry import Registry

REGISTRIES = [
    catalog.PLANNERS,
    catalog.ROBOTS,
    catalog.CROWDS,
    catalog.PREDICTORS,
    catalog.LIVE_PREDICTORS,
    catalog.BENCH_METHODS,
    catalog.EXECUTORS,
]


def _modules_after(code: str) -> list[str]:
    """The heavy modules a fresh interpreter has imported after running `code`."""
    probe = (
        f"{code}\nimport json, sys\n"
        "print(json.dumps(sorted(m for m in ('torch', 'scipy', 'numpy', 'pandas', 'matplotlib') "
        "if m in sys.modules)))"
    )
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize(
    "args", [["--version"], ["--help"], ["bench", "--help"], ["serve", "--help"]]
)
def test_the_command_line_lists_its_choices_without_importing_torch(args):
    code = (
        "import contextlib, io, sys\n"
        "from xrdt.cli import app\n"
        f"sys.argv = ['xrdt', *{args!r}]\n"
        "buf = io.StringIO()\n"
        "with contextlib.redirect_stdout(buf), contextlib.suppress(SystemExit):\n"
        "    app()\n"
    )
    assert _modules_after(code) == []


def test_bench_help_names_every_registered_choice():
    out = subprocess.run(
        [sys.executable, "-m", "xrdt.cli", "bench", "--help"],
        capture_output=True, text=True, check=True,
    ).stdout  # fmt: skip
    flat = " ".join(out.split())
    for reg in (catalog.BENCH_METHODS, catalog.CROWDS, catalog.ROBOTS, catalog.EXECUTORS):
        for name in reg.names():
            assert name in flat, (reg.kind, name)


@pytest.mark.parametrize("reg", REGISTRIES, ids=lambda r: r.kind)
def test_every_lazy_entry_resolves(reg):
    for name in reg.names():
        assert reg.get(name) is reg.get(name)  # imported once, then kept
    assert reg.check(reg.names()[0]) == reg.names()[0]


def test_lazy_entries_import_on_first_use_and_say_what_is_wrong():
    reg: Registry[object] = Registry("widget")
    reg.register_lazy("json-dumps", "json:dumps", "a function")
    reg.register_lazy("missing", "json:no_such_thing")
    assert reg.names() == ["json-dumps", "missing"]
    assert reg.describe() == "json-dumps (a function); missing"
    assert reg.get("json-dumps") is json.dumps
    with pytest.raises(AttributeError, match="no_such_thing"):
        reg.get("missing")
    with pytest.raises(ValueError, match="unknown widget 'other'; choose from json-dumps, missing"):
        reg.check("other")
    for bad in ("json", "json:", ":dumps", "json:not an attr"):
        with pytest.raises(ValueError, match="'module:attribute'"):
            reg.register_lazy("x", bad)
    with pytest.raises(ValueError, match="registered already"):
        reg.register_lazy("missing", "json:loads")


def test_the_modules_that_define_the_parts_share_the_catalog_registries():
    from xrdt.experiments.bench import BENCH_METHODS
    from xrdt.planning import HAMPPI, PLANNERS
    from xrdt.robot import HUSKY, ROBOTS

    assert PLANNERS is catalog.PLANNERS and PLANNERS.get("ha-mppi") is HAMPPI
    assert ROBOTS is catalog.ROBOTS and ROBOTS.get("husky") is HUSKY
    assert BENCH_METHODS.get("ha-mppi-xr").plan_aware
