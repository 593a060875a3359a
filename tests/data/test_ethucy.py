from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from shared_data import SHARED
from xrdt.cli import app
from xrdt.data.ethucy import SCENES, load_split, read_file, resample, sequences
from xrdt.prediction import ConstantVelocityPredictor
from xrdt.prediction.evaluation import evaluate, predict_windows
from xrdt.prediction.metrics import ade, best_of_k, fde, heading_error


def _write_fixture(root: Path) -> None:
    """Scene 'toy': ped 1 walks 25 frames straight, ped 2 only 15 frames, ped 3 the first 20."""
    rows = []
    for k in range(25):
        rows.append((10 * k, 1, 0.4 * k, 1.0))
        if 5 <= k < 20:
            rows.append((10 * k, 2, 5.0, 0.2 * k))
        if k < 20:
            rows.append((10 * k, 3, -0.3 * k, -1.0))
    folder = root / "toy" / "test"
    folder.mkdir(parents=True)
    np.savetxt(folder / "toy.txt", np.array(rows), fmt="%.2f", delimiter="\t")


def test_loader_counts_on_a_fixture(tmp_path):
    _write_fixture(tmp_path)
    w = load_split(tmp_path, "toy")
    # Ped 1 qualifies for start frames 0..5 (6 windows), ped 3 for start 0 only, ped 2 never.
    assert len(w) == 7 and w.obs.shape == (7, 8, 2) and w.future.shape == (7, 12, 2)
    assert w.dt == pytest.approx(0.4)
    # The first window has ped 1 and ped 3: each sees the other as a neighbour.
    assert w.neighbours.shape[1] == 1
    np.testing.assert_allclose(w.neighbours[0, 0, 0], [0.0, -2.0])
    # Constant velocity is exact on straight lines.
    pred = predict_windows(ConstantVelocityPredictor, w.obs, 12, w.dt)
    assert ade(pred, w.future) == pytest.approx(0.0, abs=1e-9)


def test_resample_to_10hz(tmp_path):
    _write_fixture(tmp_path)
    w = resample(load_split(tmp_path, "toy"), 10.0)
    assert w.obs.shape[1] == 29 and w.future.shape[1] == 48 and w.dt == pytest.approx(0.1)
    np.testing.assert_allclose(np.diff(w.obs[0, :, 0]), 0.1, atol=1e-9)  # 0.4 m per 0.4 s
    with pytest.raises(ValueError, match="integer multiple"):
        resample(load_split(tmp_path, "toy"), 3.0)


def test_malformed_files_are_clear_errors(tmp_path):
    bad = tmp_path / "bad.txt"
    bad.write_text("1\t2\t3\n")
    with pytest.raises(ValueError, match="expected 4 columns"):
        read_file(bad)
    bad.write_text("a b c d\n")
    with pytest.raises(ValueError, match=r"bad\.txt"):
        read_file(bad)
    with pytest.raises(FileNotFoundError, match="no ETH/UCY split folder"):
        load_split(tmp_path, "nowhere")


def test_sequences_require_full_presence():
    data = np.array([[f, 1, f, 0] for f in range(19)], dtype=float)  # one frame short
    obs, _, _ = sequences(data)
    assert len(obs) == 0


def test_metrics():
    truth = np.zeros((2, 3, 2))
    pred = truth.copy()
    pred[0, :, 0] = [1, 2, 3]
    assert ade(pred, truth) == pytest.approx(1.0)
    assert fde(pred, truth) == pytest.approx(1.5)
    samples = np.stack([pred, truth])
    assert best_of_k(samples, truth) == (0.0, 0.0)
    last = np.array([[0.0, -1.0], [0.0, -1.0]])
    t2 = np.stack([np.stack([[0, 0], [0, 1], [0, 2]])] * 2).astype(float)
    p2 = t2.copy()
    p2[1, -1] = [3.0, -1.0]  # predicted to the side: 90° off
    assert heading_error(p2, t2, last) == pytest.approx(np.pi / 4)


@pytest.mark.skipif(not SHARED.exists(), reason="shared ETH/UCY data not available")
def test_constant_velocity_reproduces_the_reference():
    res = [
        evaluate("cv", *(lambda w: (w.obs, w.future, w.dt))(load_split(SHARED, s))) for s in SCENES
    ]
    avg_ade = np.mean([r["ade"] for r in res])
    avg_fde = np.mean([r["fde"] for r in res])
    assert abs(avg_ade - 0.53) <= 0.01 and abs(avg_fde - 1.15) <= 0.01
    assert abs(res[0]["ade"] - 1.08) <= 0.01 and abs(res[0]["fde"] - 2.28) <= 0.01  # eth


@pytest.mark.skipif(not SHARED.exists(), reason="shared ETH/UCY data not available")
def test_eval_cli(tmp_path):
    r = CliRunner().invoke(
        app,
        [
            "eval",
            "--dataset",
            "ethucy",
            "--predictor",
            "cv",
            "--data",
            str(SHARED),
            "--out",
            str(tmp_path),
        ],
    )
    assert r.exit_code == 0, r.output
    assert "0.53 / 1.15" in r.output
    assert (tmp_path / "eval.json").exists()


def test_eval_cli_errors(tmp_path):
    r = CliRunner().invoke(app, ["eval", "--data", str(tmp_path)])
    assert r.exit_code == 2 and "no ETH/UCY split folder" in r.output
    r = CliRunner().invoke(app, ["eval", "--dataset", "kitti"])
    assert r.exit_code == 2 and "unknown dataset" in r.output


def test_eval_without_data_says_how_to_give_it(monkeypatch):
    monkeypatch.delenv("XRDT_ETHUCY", raising=False)
    r = CliRunner().invoke(app, ["eval", "--predictor", "cv"])
    assert r.exit_code == 2 and "XRDT_ETHUCY" in " ".join(r.output.split())


@pytest.mark.skipif(not SHARED.exists(), reason="shared ETH/UCY data not available")
def test_eval_takes_the_data_from_the_environment(monkeypatch):
    monkeypatch.setenv("XRDT_ETHUCY", str(SHARED))
    r = CliRunner().invoke(app, ["eval", "--predictor", "cv"])
    assert r.exit_code == 0 and "0.53 / 1.15" in r.output
