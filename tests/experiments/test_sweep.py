"""Sweeps: a grid of cells over seeded trials, resumable, identical on every executor."""

import json
from pathlib import Path

import pytest
from sweep_helpers import _strip, small_sweep
from typer.testing import CliRunner

from xrdt.cli import app
from xrdt.experiments.executors import LocalExecutor, make_executor
from xrdt.experiments.sweeps import cell_name, load_sweep, run_sweep

runner = CliRunner()


@pytest.mark.slow
def test_a_sweep_writes_each_cell_and_a_restart_runs_only_the_missing_ones(tmp_path):
    cfg = small_sweep()
    first = run_sweep(cfg, tmp_path, LocalExecutor(2))
    assert first["ran"] == 4 and first["skipped_cells"] == 0
    files = sorted(p.name for p in (tmp_path / "cells").glob("*.json"))
    assert files == sorted(f"{cell_name(c)}.json" for c in cfg.cells())
    assert not list((tmp_path / "cells").glob("*.tmp"))
    # A run stopped after the first cell: only the second one runs again, with the same rows.
    (tmp_path / "cells" / files[1]).unlink()
    again = run_sweep(cfg, tmp_path, LocalExecutor(1))
    assert again["ran"] == 2 and again["skipped_cells"] == 1
    assert _strip(again["rows"]) == _strip(first["rows"])
    # Nothing left to do.
    assert run_sweep(cfg, tmp_path, LocalExecutor(1))["ran"] == 0
    # Other settings in the same folder are an error, not a silent mix.
    with pytest.raises(ValueError, match="other settings"):
        run_sweep(small_sweep(seed=5), tmp_path, LocalExecutor(1))


def test_sweep_files_are_validated_with_errors_naming_the_field(tmp_path):
    bad = tmp_path / "s.yaml"
    bad.write_text("grid: {method: [teleport]}\n")
    with pytest.raises(ValueError, match="teleport"):
        load_sweep(bad)
    bad.write_text("grid: {sigma: [1.5]}\n")
    with pytest.raises(ValueError, match="sigma"):
        load_sweep(bad)
    bad.write_text("trials: 0\n")
    with pytest.raises(ValueError, match="trials"):
        load_sweep(bad)
    shipped = load_sweep(Path(__file__).parents[2] / "configs" / "sweep_example.yaml")
    assert len(shipped.cells()) == 12
    damaged = tmp_path / "out" / "cells"
    damaged.mkdir(parents=True)
    cfg = small_sweep()
    (damaged / f"{cell_name(cfg.cells()[0])}.json").write_text("{not json")
    with pytest.raises(ValueError, match="damaged"):
        run_sweep(cfg, tmp_path / "out", LocalExecutor(1))
    (tmp_path / "file").write_text("")
    with pytest.raises(ValueError, match="not a folder"):
        run_sweep(cfg, tmp_path / "file", LocalExecutor(1))


def test_executor_names_and_arguments_are_checked():
    with pytest.raises(ValueError, match="unknown executor 'slurm'"):
        make_executor("slurm")
    with pytest.raises(ValueError, match="--address applies to --executor ray"):
        make_executor("local", address="127.0.0.1:6379")
    with pytest.raises(ValueError, match="--workers"):
        make_executor("local", workers=-1)


@pytest.mark.slow
def test_xrdt_sweep_writes_a_table_and_results(tmp_path):
    f = tmp_path / "sweep.json"
    f.write_text(json.dumps(small_sweep().model_dump(mode="json")))
    r = runner.invoke(app, ["sweep", str(f), "--out", str(tmp_path / "o"), "--workers", "2"])
    assert r.exit_code == 0, r.output
    data = json.loads((tmp_path / "o" / "results.json").read_text())
    assert len(data["trials"]) == 4 and len(data["cells"]) == 2
    assert "vanilla" in (tmp_path / "o" / "table.md").read_text()
    r = runner.invoke(app, ["sweep", str(f), "--out", str(tmp_path / "o")])
    assert r.exit_code == 0 and "2 cells were finished already" in r.output
