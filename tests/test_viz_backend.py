"""Importing xrdt's figure modules selects no matplotlib backend and loads no pyplot (the
promise of `xrdt/viz/__init__.py`): a user's notebook keeps its backend and its figures."""

import subprocess
import sys


def test_figure_modules_load_no_pyplot():
    mods = [
        "xrdt.viz",
        "xrdt.viz.bench",
        "xrdt.viz.calibration",
        "xrdt.viz.world",
        "xrdt.viz.atlas",
        "xrdt.viz.episode",
        "xrdt.viz.sessions",
    ]
    code = (
        "import importlib, sys\n"
        f"for m in {mods!r}: importlib.import_module(m)\n"
        "loaded = [m for m in sys.modules if m.startswith('matplotlib.pyplot')]\n"
        "assert not loaded, loaded\n"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
