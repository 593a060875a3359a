"""Σ_h(t) of an ATLAS run measured in closed loop (`xrdt sigma`): written beside the offline one,
used by the planner's predictor by default, checked when loaded."""

import json
import shutil
from itertools import pairwise

import numpy as np
import pytest
from typer.testing import CliRunner

from xrdt.cli import app
from xrdt.prediction.atlas.predictor import ATLASPredictor
from xrdt.prediction.atlas.run import CLOSED_LOOP_FILE, load_run


@pytest.fixture(scope="module")
def measured(trained, tmp_path_factory):
    run = tmp_path_factory.mktemp("cl") / "run"
    shutil.copytree(trained[0], run)
    args = ["sigma", "--run", str(run), "--peds", "1", "--trials", "1", "--samples", "64"]
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 0, res.output
    return run, res.output


def test_sigma_writes_the_closed_loop_covariance_beside_the_offline_one(measured):
    run, output = measured
    payload = json.loads((run / CLOSED_LOOP_FILE).read_text())
    sigma = np.asarray(payload["sigma_h"])
    r = load_run(run)
    assert sigma.shape == r.sigma_h.shape == (r.config.model.pred, 2, 2)
    counts = payload["windows_per_step"]
    assert counts[0] > 50 and all(a >= b for a, b in pairwise(counts))
    trace = np.trace(sigma, axis1=1, axis2=2)
    assert 0 < trace[0] < trace[-1]  # the error grows along the horizon
    # arrivals (within 1 m of the last goal, as for the Kalman filter's Σ_h) are kept apart
    assert payload["arrival_m"] == 1.0
    arriving = payload["arrival_windows_per_step"]
    assert arriving[-1] > 0 and len(payload["arrival_sigma_h"]) == len(sigma)
    w = np.add(counts, arriving)[:, None, None]
    mixed = (
        sigma * np.asarray(counts)[:, None, None]
        + np.asarray(payload["arrival_sigma_h"]) * np.asarray(arriving)[:, None, None]
    ) / w
    np.testing.assert_allclose(payload["all_sigma_h"], mixed, rtol=1e-9)
    assert payload["measured_with"]["seeds"] == [20_000, 20_000]
    # measured in the walking frame of each prediction; the heading frame's kept for comparison
    assert payload["frame"].startswith("walking") and r.frame() == "walking"
    head = np.asarray(payload["heading"]["sigma_h"])
    assert payload["heading"]["frame"].startswith("last observed pose heading")
    np.testing.assert_allclose(np.trace(head, axis1=1, axis2=2), trace, rtol=1e-9)
    assert not np.allclose(head, sigma)
    assert sum(payload["outcomes"].values()) == 1
    text = " ".join(output.split())
    assert "closed loop" in text and "1s" in text and "4s" in text and "heading" in text
    # the planner's predictor takes it by default; atlas-offline keeps the validation split's
    np.testing.assert_allclose(ATLASPredictor.load(run).sigma_h, sigma)
    np.testing.assert_allclose(ATLASPredictor.load(run, sigma="offline").sigma_h, r.sigma_h)


def test_a_run_without_it_falls_back_and_a_damaged_one_is_an_error(measured, trained, tmp_path):
    np.testing.assert_allclose(
        ATLASPredictor.load(trained[0]).sigma_h, load_run(trained[0]).sigma_h
    )
    with pytest.raises(FileNotFoundError, match="xrdt sigma"):
        ATLASPredictor.load(trained[0], sigma="closed-loop")
    run = tmp_path / "run"
    shutil.copytree(measured[0], run)
    path = run / CLOSED_LOOP_FILE
    payload = json.loads(path.read_text())
    payload["sigma_h"] = payload["sigma_h"][:-1]
    path.write_text(json.dumps(payload))
    with pytest.raises(ValueError, match="shape"):
        load_run(run)
    path.write_text("{not json")
    with pytest.raises(ValueError, match="damaged"):
        load_run(run)
    neg = np.asarray(json.loads((measured[0] / CLOSED_LOOP_FILE).read_text())["sigma_h"])
    neg[3] *= -1
    path.write_text(json.dumps({"sigma_h": neg.tolist()}))
    with pytest.raises(ValueError, match="positive semi-definite"):
        load_run(run)


def test_no_trials_or_no_crowd_is_a_clear_error(trained):
    from xrdt.experiments.closed_loop_sigma import measure

    with pytest.raises(ValueError, match="trials"):
        measure(trained[0], trials=0)
    for peds in ([], [0, 2]):
        with pytest.raises(ValueError, match="peds must list"):
            measure(trained[0], peds=peds)


def test_sigma_dry_run_writes_nothing(measured, trained, tmp_path, monkeypatch):
    import xrdt.experiments.closed_loop_sigma as cls

    payload = json.loads((measured[0] / CLOSED_LOOP_FILE).read_text())
    monkeypatch.setattr(cls, "measure", lambda *a, **k: payload)  # the measurement is above
    run = tmp_path / "run"
    shutil.copytree(trained[0], run)
    res = CliRunner().invoke(app, ["sigma", "--run", str(run), "--dry-run"])
    assert res.exit_code == 0, res.output
    assert not (run / CLOSED_LOOP_FILE).exists() and "closed loop" in res.output
    res = CliRunner().invoke(app, ["sigma", "--run", str(tmp_path / "none")])
    assert res.exit_code == 2 and "not found" in " ".join(res.output.split())
