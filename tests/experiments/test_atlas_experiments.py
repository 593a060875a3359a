"""Experiments with ATLAS: the bench with an ATLAS run, the ablation, ETH/UCY."""

from __future__ import annotations

import json

import numpy as np
import pytest

from shared_data import SHARED as ETHUCY


def test_bench_with_atlas_takes_the_pretrained_run_or_a_complete_one(tmp_path, monkeypatch):
    from xrdt.experiments.benchrun import run_benchmark
    from xrdt.prediction.atlas import pretrained

    monkeypatch.setattr(pretrained, "PRETRAINED", tmp_path / "not-installed")
    with pytest.raises(FileNotFoundError, match="make atlas-model"):
        run_benchmark(
            scenario="corridor",
            peds=[1],
            trials=1,
            methods=["ha-mppi"],
            out=tmp_path,
            predictor="atlas",
        )
    with pytest.raises(FileNotFoundError, match="missing"):
        run_benchmark(
            scenario="corridor",
            peds=[1],
            trials=1,
            methods=["ha-mppi"],
            out=tmp_path,
            predictor="atlas",
            atlas_run=tmp_path,
        )
    with pytest.raises(ValueError, match="unknown predictor"):
        run_benchmark(
            scenario="corridor",
            peds=[1],
            trials=1,
            methods=["ha-mppi"],
            out=tmp_path,
            predictor="lstm",
        )


def test_cli_ablation_writes_the_table_and_figure(sessions, tmp_path):
    from typer.testing import CliRunner

    from xrdt.cli import app

    cfg = tmp_path / "abl.yaml"
    cfg.write_text(
        "epochs: 1\nbatch_size: 32\nautoencoder: {epochs: 1, frames_per_session: 20}\n"
        "model: {heads: 2, dropout: 0.0}\n"
    )
    out = tmp_path / "abl"
    res = CliRunner().invoke(
        app,
        [
            "ablation",
            *("--data", str(sessions), "--out", str(out), "--config", str(cfg)),
            *("--d-model", "16", "--row", "H", "--row", "ATLAS (TGXA)"),
            *("--test", f"every={sessions}:all"),
        ],
    )
    assert res.exit_code == 0, res.output
    payload = json.loads((out / "ablation.json").read_text())
    assert list(payload["rows"]) == ["CV", "CV-3", "KF", "H", "ATLAS (TGXA)"]
    md = (out / "ablation.md").read_text()
    assert (out / "turning_example.png").exists() and "| ATLAS (TGXA) |" in md
    # the baselines are the classical ones on the same windows
    cv = payload["rows"]["CV"]
    assert 0 < cv["ade"] < cv["fde"]
    # the extra test set: every session of the folder, scored by the same models
    every = payload["tests"]["every"]
    assert every["split"] == "all" and every["windows"] > payload["tests"]["test"]["windows"]
    assert list(every["rows"]) == list(payload["rows"]) and "Test set every" in md
    assert "every: the all split" in " ".join(res.output.split())
    runner = CliRunner()
    bad = runner.invoke(app, ["ablation", "--data", str(sessions), "--test", "robots"])
    assert bad.exit_code == 2 and "NAME=FOLDER" in bad.output.replace("\n", "")
    bad = runner.invoke(app, ["ablation", "--data", str(sessions), "--test", f"x={tmp_path}"])
    assert bad.exit_code == 2 and "splits.json" in bad.output.replace("\n", "")
    bad = runner.invoke(
        app, ["ablation", "--data", str(sessions), "--out", str(tmp_path / "y"), "--row", "HP"]
    )
    assert bad.exit_code == 2 and "unknown ablation 'HP'" in " ".join(bad.output.split())


@pytest.mark.skipif(not ETHUCY.is_dir(), reason="shared ETH/UCY data not available")
def test_cli_ethucy_trains_the_h_p_variant(tmp_path):
    from typer.testing import CliRunner

    from xrdt.cli import app

    cfg = tmp_path / "eth.yaml"
    cfg.write_text(
        "data: ethucy\nepochs: 1\nbatch_size: 64\nmax_train_windows: 300\nmax_eval_windows: 100\n"
        "model: {d_model: 16, heads: 2, obs: 8, pred: 12, dt: 0.4, use_social: true, "
        "use_scene: false, use_gaze: false, person_features: 4}\n"
    )
    out = tmp_path / "eth"
    res = CliRunner().invoke(
        app,
        [
            "ethucy",
            *("--data", str(ETHUCY), "--config", str(cfg), "--out", str(out)),
            *("--scenes", "hotel"),
        ],
    )
    assert res.exit_code == 0, res.output
    row = json.loads((out / "ethucy.json").read_text())["scenes"]["hotel"]
    assert row["cv"]["ade"] == pytest.approx(0.32, abs=0.01)  # the shared reference
    assert np.isfinite(row["atlas_hp"]["ade"])
    bad = tmp_path / "bad.yaml"
    bad.write_text("data: ethucy\nmodel: {use_gaze: true}\n")
    res = CliRunner().invoke(
        app, ["ethucy", "--data", str(ETHUCY), "--config", str(bad), "--out", str(out)]
    )
    assert res.exit_code == 2 and "no video or gaze" in res.output
