"""The user's own trajectory data: formats, gaps, duplicates, empty input, units, the CLI."""

import json
import warnings
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from shared_data import SHARED
from xrdt.cli import app
from xrdt.data.trajectories import load_trajectories, read_table, sequences
from xrdt.prediction import ConstantVelocityPredictor
from xrdt.prediction.evaluation import evaluate_trajectories, predict_windows
from xrdt.prediction.metrics import ade

runner = CliRunner()


def _walk_with_gap(path: Path, gap_s: float = 2.0, dt: float = 0.4) -> None:
    """One person walking +x at 1.2 m/s for 30 steps, unseen for `gap_s` (the scene is empty),
    then walking −y for 30 steps: a window spanning the gap would join the two legs."""
    rows = ["t,id,x,y"]
    for k in range(30):
        rows.append(f"{k * dt:.3f},7,{1.2 * k * dt:.4f},0.0")
    t1 = 30 * dt + gap_s
    for k in range(30):
        rows.append(f"{t1 + k * dt:.3f},7,40.0,{-1.2 * k * dt:.4f}")
    path.write_text("\n".join(rows) + "\n")


def test_windows_never_span_a_time_gap(tmp_path):
    csv = tmp_path / "gap.csv"
    _walk_with_gap(csv)
    w = load_trajectories(csv)
    assert w.dt == pytest.approx(0.4)
    # 30 steps per leg give 30 − 20 + 1 = 11 windows each; none across the gap.
    assert len(w) == 22
    # Constant velocity is exact on each straight leg, so any gap-spanning window would show.
    assert ade(
        predict_windows(ConstantVelocityPredictor, w.obs, 12, w.dt), w.future
    ) == pytest.approx(0.0, abs=1e-9)
    res = evaluate_trajectories(csv, ["cv"])
    assert res["rows"]["gap"]["windows"] == 22
    assert res["rows"]["gap"]["cv"]["ade"] == pytest.approx(0.0, abs=1e-9)


def test_sequences_split_a_track_at_a_gap():
    steps = [*range(20), *range(22, 42)]  # two steps missing for everybody
    data = np.array([[s, 1, 0.1 * s, 0.0] for s in steps], dtype=float)
    obs, _, _ = sequences(data)
    assert len(obs) == 2  # one window per 20-step piece, none across
    assert np.allclose(obs[1, 0], [2.2, 0.0])


def test_duplicate_rows_name_the_file_line_and_id(tmp_path):
    f = tmp_path / "dup.txt"
    f.write_text("0 1 0.0 0.0\n10 1 0.5 0.0\n10 2 3.0 1.0\n10 1 0.6 0.0\n")
    with pytest.raises(ValueError, match=r"dup\.txt, line 4: duplicate row for id 1 at frame 10"):
        read_table(f)


def test_empty_input_and_zero_windows_are_errors(tmp_path):
    empty = tmp_path / "empty.csv"
    empty.write_text("t,id,x,y\n")
    with pytest.raises(ValueError, match="no trajectory rows"):
        evaluate_trajectories(empty, ["cv"])
    short = tmp_path / "short.txt"
    short.write_text("".join(f"{10 * k} 1 {0.5 * k} 0\n" for k in range(12)))
    with pytest.raises(ValueError, match="no window of 8 \\+ 12 frames"):
        evaluate_trajectories(short, ["cv"])
    r = runner.invoke(app, ["eval", "--trajectories", str(short)])
    assert r.exit_code == 2 and "no window" in r.output and "nan" not in r.output
    r = runner.invoke(app, ["eval", "--trajectories", str(tmp_path / "absent")])
    assert r.exit_code == 2 and "no trajectory file or folder" in r.output


def test_implausible_speeds_warn_about_units(tmp_path):
    f = tmp_path / "mm.csv"
    f.write_text("frame,id,x,y\n" + "".join(f"{k},1,{500.0 * k},0\n" for k in range(25)))
    with pytest.warns(UserWarning, match="implausible for people"):
        t = read_table(f, dt=0.4)
    assert t.warnings
    r = runner.invoke(app, ["eval", "--trajectories", str(f), "--dt", "0.4"])
    assert r.exit_code == 0, r.output
    assert "warning" in r.output and "implausible" in r.output


def test_dt_is_checked_against_the_time_stamps_and_the_grid(tmp_path):
    f = tmp_path / "walk.csv"
    f.write_text("t,id,x,y\n" + "".join(f"{0.1 * k:.2f},3,{0.13 * k:.3f},0\n" for k in range(70)))
    assert read_table(f).dt == pytest.approx(0.1)
    with pytest.raises(ValueError, match="does not match the time stamps"):
        read_table(f, dt=0.4)
    times = (0.0, 0.1, 0.2, 0.3, 0.35, 0.4, 0.5, 0.6)
    f.write_text("t,id,x,y\n" + "".join(f"{t},1,{t},0\n" for t in times))
    with pytest.raises(ValueError, match=r"line 6: t = 0\.35 s is not on the grid"):
        read_table(f)
    bad = tmp_path / "cols.csv"
    bad.write_text("time,pid,x,y\n0,1,0,0\n")
    with pytest.raises(ValueError, match="lacks the column"):
        read_table(bad)
    nan = tmp_path / "nan.txt"
    nan.write_text("0 1 0 0\n10 1 nan 0\n")
    with pytest.raises(ValueError, match="line 2: contains NaN"):
        read_table(nan)


def test_cli_on_a_folder_shows_window_counts_and_writes_json(tmp_path):
    folder = tmp_path / "mine"
    folder.mkdir()
    _walk_with_gap(folder / "a.csv")
    (folder / "b.csv").write_text(
        "t,id,x,y\n" + "".join(f"{0.4 * k:.2f},1,{0.5 * k:.3f},{0.02 * k:.3f}\n" for k in range(25))
    )
    out = tmp_path / "out"
    r = runner.invoke(
        app,
        ["eval", "--trajectories", str(folder), "--predictor", "cv", "--scene-name", "lab"],
        catch_exceptions=False,
        env={"COLUMNS": "150"},
    )
    assert r.exit_code == 0, r.output
    assert "windows" in r.output and "22" in r.output
    r = runner.invoke(app, ["eval", "--trajectories", str(folder), "--out", str(out)])
    rows = json.loads((out / "eval.json").read_text())["rows"]
    assert rows["a"]["windows"] == 22 and rows["b"]["windows"] == 6
    assert rows["all"]["windows"] == 28 and set(rows["all"]) == {"windows", "cv", "kf"}


def test_unknown_predictor_is_checked_before_loading(tmp_path):
    r = runner.invoke(app, ["eval", "--predictor", "foo", "--trajectories", str(tmp_path / "x")])
    assert r.exit_code == 2 and "unknown predictor 'foo'" in r.output


@pytest.mark.skipif(not SHARED.exists(), reason="shared ETH/UCY data not available")
def test_shared_ethucy_test_files_through_the_generic_path():
    """The generic reader gives the ETH/UCY loader's windows and the reference CV numbers."""
    from xrdt.data.ethucy import load_split

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # real data must not trip the units warning
        res = evaluate_trajectories(SHARED / "eth" / "test", ["cv"], scene_name="eth")
    row = res["rows"]["eth"]
    assert row["windows"] == len(load_split(SHARED, "eth")) == 364
    assert row["cv"]["ade"] == pytest.approx(1.0755, abs=1e-4)
    assert row["cv"]["fde"] == pytest.approx(2.2819, abs=1e-4)
