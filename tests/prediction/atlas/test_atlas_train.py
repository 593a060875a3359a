"""ATLAS training: the artifact, resume, Σ_h(t), the train/eval CLI."""

from __future__ import annotations

import json

import numpy as np

from xrdt.prediction.atlas.model import (
    ATLAS,
)


def test_training_writes_a_complete_artifact(trained):
    run, _, result, _ = trained
    for name in (
        "config.json",
        "model.safetensors",
        "scene_autoencoder.safetensors",
        "normaliser.json",
        "residuals.json",
        "metrics.csv",
        "metrics.json",
        "loss.png",
        "checkpoint.pt",
    ):
        assert (run / name).exists(), name
    assert len(result["history"]) == 3
    assert result["history"][-1]["train_loss"] < result["history"][0]["train_loss"]
    assert np.isfinite(result["test"]["ade"]) and result["test"]["fde"] >= 0
    assert json.loads((run / "metrics.json").read_text())["best_epoch"] == result["best_epoch"]


def test_save_load_round_trip_gives_identical_outputs(trained):
    from xrdt.prediction.atlas.evaluate import predict
    from xrdt.prediction.atlas.run import load_run

    run, data, _, _ = trained
    r = load_run(run)
    a = predict(r.model, data.test, r.normaliser)
    b = predict(load_run(run).model, data.test, r.normaliser)
    np.testing.assert_array_equal(a, b)
    ref = ATLAS(r.config.model)
    from safetensors.torch import load_file

    ref.load_state_dict(load_file(str(run / "model.safetensors")))
    np.testing.assert_array_equal(predict(ref, data.test, r.normaliser), a)


def test_sigma_h_is_positive_definite_and_grows(trained):
    from xrdt.prediction.atlas.run import load_run

    sigma = load_run(trained[0]).sigma_h
    assert sigma.shape == (40, 2, 2)
    assert (np.linalg.eigvalsh(sigma) > 0).all()
    tr = np.trace(sigma, axis1=1, axis2=2)
    assert tr[-1] > tr[19] > tr[4] > tr[0]


def test_sigma_h_is_in_the_walking_frame_and_the_same_residuals_in_the_heading_frame(trained):
    from xrdt.prediction.atlas.evaluate import predict, residual_covariance
    from xrdt.prediction.atlas.run import load_run

    run, data, _, _ = trained
    r = load_run(run)
    assert r.sigma_frame == "walking" and r.frame("offline") == "walking"
    pred = predict(r.model, data.val, r.normaliser)
    walking = residual_covariance(pred, data.val, r.normaliser)
    heading = residual_covariance(pred, data.val, r.normaliser, frame="heading")
    np.testing.assert_allclose(r.sigma_h, walking, rtol=1e-6)
    # a rotation per window: the total variance is the same in both frames, its split is not
    np.testing.assert_allclose(np.trace(walking, axis1=1, axis2=2),
                               np.trace(heading, axis1=1, axis2=2), rtol=1e-9)  # fmt: skip
    assert not np.allclose(walking, heading)


def test_the_walking_frame_follows_the_predicted_path_and_falls_back_when_standing():
    from types import SimpleNamespace

    import pytest
    import torch

    from xrdt.data.features import walking_yaws
    from xrdt.prediction.atlas.evaluate import residual_covariance

    mean = np.zeros((3, 5, 2))
    mean[0, :, 1] = np.arange(1, 6)  # walks along +y
    mean[1, :, 0] = -np.arange(1, 6)  # along -x
    yaw = walking_yaws(mean, np.zeros((3, 2)), np.array([0.0, 0.0, 0.7]))
    np.testing.assert_allclose(yaw, [np.pi / 2, np.pi, 0.7])  # the third stands: its heading
    # A person predicted to walk sideways in the head's frame (+y) who is 0.1 m further along
    # that path at every step: all of the error is along-track in the walking frame.
    pred = np.zeros((1, 5, 3))
    pred[0, :, 1] = np.arange(1, 6)
    truth = pred.copy()
    truth[0, :, 1] += 0.1
    data = SimpleNamespace(target=torch.zeros(1, 5, 3))
    norm = SimpleNamespace(invert=lambda _name, x: x + truth)
    walking = residual_covariance(pred, data, norm)
    heading = residual_covariance(pred, data, norm, frame="heading")
    np.testing.assert_allclose(walking[:, 0, 0], 0.01)
    np.testing.assert_allclose(walking[:, 1, 1], 0.0, atol=1e-12)
    np.testing.assert_allclose(heading[:, 1, 1], 0.01)
    np.testing.assert_allclose(heading[:, 0, 0], 0.0, atol=1e-12)
    with pytest.raises(ValueError, match="walking or heading"):
        residual_covariance(pred, data, norm, frame="body")


def test_resume_continues_after_the_last_epoch(trained, tmp_path):
    import shutil

    from xrdt.prediction.atlas.train import train

    run, data, _, cfg = trained
    copy = tmp_path / "run"
    shutil.copytree(run, copy)
    more = cfg.model_copy(update={"epochs": 4})
    result = train(more, data, copy, resume=True, progress=False)
    assert [h["epoch"] for h in result["history"]] == [0, 1, 2, 3]


def test_cli_train_eval_and_errors(sessions, tmp_path):
    from typer.testing import CliRunner

    from xrdt.cli import app

    cfg = tmp_path / "tiny.yaml"
    cfg.write_text(
        "epochs: 5\nbatch_size: 32\nautoencoder: {epochs: 1, frames_per_session: 20}\n"
        "model: {d_model: 32, heads: 2, dropout: 0.0, use_scene: false}\n"
    )
    run = tmp_path / "run"
    runner = CliRunner()
    base = ["train", "--data", str(sessions), "--config", str(cfg)]
    res = runner.invoke(
        app, [*base, "--out", str(run), "--epochs", "2", "--d-model", "16", "--threads", "1",
              "--max-windows", "40"],
    )  # fmt: skip
    assert res.exit_code == 0, res.output
    assert (run / "model.safetensors").exists() and "ADE" in res.output
    saved = json.loads((run / "config.json").read_text())
    assert (saved["epochs"], saved["model"]["d_model"], saved["threads"]) == (2, 16, 1)
    assert saved["max_train_windows"] == 40
    # not a terminal: one log line per epoch, with the loss, validation ADE, time and what is left
    lines = [ln for ln in res.output.splitlines() if ln.startswith("epoch ")]
    assert [ln.split(":")[0] for ln in lines] == ["epoch 1/2", "epoch 2/2"], res.output
    assert all("loss" in ln and "val ADE" in ln and "left" in ln for ln in lines)
    res = runner.invoke(app, [*base, "--out", str(tmp_path / "x"), "--d-model", "17"])
    assert res.exit_code == 2 and "not divisible by heads" in " ".join(res.output.split())
    res = runner.invoke(
        app, ["eval", "--run", str(run), "--data", str(sessions), "--out", str(run)]
    )
    assert res.exit_code == 0, res.output
    assert "@4.0s" in res.output
    fp32 = json.loads((run / "eval.json").read_text())
    # the baselines on the same windows, printed beside the model
    assert set(fp32["baselines"]) == {"CV", "CV-3", "KF"}
    assert all(fp32["baselines"][k]["windows"] == fp32["windows"] for k in fp32["baselines"])
    for name in ("ATLAS", "CV-3", "KF"):
        assert name in res.output
    if fp32["ade"] >= min(b["ade"] for b in fp32["baselines"].values()):
        assert "no better than" in res.output
    res = runner.invoke(
        app, ["eval", "--run", str(run), "--data", str(sessions), "--int8", "--out", str(run)]
    )
    assert res.exit_code == 0 and "(int8)" in res.output, res.output
    int8 = json.loads((run / "eval.json").read_text())
    assert int8["ade"] != fp32["ade"] and abs(int8["ade"] - fp32["ade"]) < 0.05 * fp32["ade"]
    res = runner.invoke(app, ["eval", "--run", str(tmp_path), "--data", str(sessions)])
    assert res.exit_code == 2 and "missing" in res.output
    bad = tmp_path / "bad.yaml"
    bad.write_text("epochs: 1\nlearning_rate: 3\n")
    res = runner.invoke(app, ["train", "--data", str(sessions), "--config", str(bad)])
    assert res.exit_code == 2 and "learning_rate" in res.output
    res = runner.invoke(app, ["train", "--data", str(tmp_path), "--out", str(tmp_path / "r")])
    assert res.exit_code == 2 and "splits.json" in res.output


def test_shipped_training_configs_load():
    """Every ATLAS training recipe in configs/ is a valid TrainConfig (a typo there would only
    show after the data preparation of a long run)."""
    from pathlib import Path

    from xrdt.prediction.atlas.config import load_train_config

    root = Path(__file__).parents[3] / "configs"
    names = sorted(p.name for p in root.glob("atlas_*.yaml"))
    assert "atlas_closed_loop.yaml" in names
    for name in names:
        load_train_config(root / name)
    assert load_train_config(root / "atlas_closed_loop.yaml").model.d_model == 64
