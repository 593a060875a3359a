"""Σ_h(t) of an ATLAS run measured in closed loop (`xrdt sigma`): written beside the offline one,
used by the planner's predictor by default, checked when loaded."""

import json
import shutil
from itertools import pairwise
from pathlib import Path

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


SHORT = str(Path(__file__).parents[1] / "fixtures" / "scenarios" / "short_corridor.yaml")


def test_the_kalman_filter_is_measured_the_same_way_and_not_kept_off_its_defaults():
    args = ["sigma", "--predictor", "kf", "--scenario", SHORT, "--peds", "1", "--trials", "1"]
    res = CliRunner().invoke(app, [*args, "--samples", "64"])
    assert res.exit_code == 0, res.output
    text = " ".join(res.output.split())
    assert "the Kalman filter" in text and "walks without a robot" in text and "4s" in text
    assert "1 trials (1 goal" in text and "not kept" in text  # not the defaults kf-closed-loop uses


def test_kalman_residuals_in_closed_loop_differ_from_the_walks_spread():
    from xrdt.experiments.closed_loop_sigma import KF_HORIZON, measure
    from xrdt.sim.walks import kalman_residual_covariance

    p = measure(None, predictor="kf", scenario=SHORT, peds=[1], trials=1, samples=64)
    sigma = np.asarray(p["sigma_h"])
    assert sigma.shape == (KF_HORIZON, 2, 2) and p["dt"] == 0.1
    assert p["measured_with"]["predictor"] == "kf" and p["outcomes"]["goal"] == 1
    counts = p["windows_per_step"]
    assert counts[0] > 50 and all(a >= b for a, b in pairwise(counts))
    trace = np.trace(sigma, axis1=1, axis2=2)
    assert 0 < trace[0] < trace[-1]
    # "heading" is the filter's velocity direction: the same residuals, another frame
    head = np.asarray(p["heading"]["sigma_h"])
    np.testing.assert_allclose(np.trace(head, axis1=1, axis2=2), trace, rtol=1e-9)
    walks = kalman_residual_covariance(SHORT)
    assert not np.allclose(sigma, walks, rtol=0.1)


def test_kf_closed_loop_uses_the_kept_measurement(tmp_path, monkeypatch):
    from xrdt.experiments.closed_loop_sigma import _measured_with, kalman_closed_loop_sigma
    from xrdt.experiments.predictors import LIVE_PREDICTORS, LiveSetup
    from xrdt.sim.scenario import load_scenario

    monkeypatch.setenv("XRDT_CACHE_DIR", str(tmp_path / "cache"))
    sigma = np.stack([np.diag([0.01 * (k + 1), 0.02 * (k + 1)]) for k in range(40)])
    default = _measured_with("kf", SHORT, [1, 2], 10, 20_000, "ha-mppi", 1024, "offline")
    payload = {"sigma_h": sigma.tolist(), "measured_with": default}
    np.testing.assert_allclose(kalman_closed_loop_sigma(SHORT, measured=payload), sigma)
    other = {**payload, "measured_with": {**default, "trials": 1}}
    with pytest.raises(ValueError, match="defaults"):
        kalman_closed_loop_sigma(SHORT, measured=other)
    # kept: a later use reads it instead of driving 20 trials (which would raise here)
    import xrdt.experiments.closed_loop_sigma as cls

    monkeypatch.setattr(cls, "measure", lambda *a, **k: pytest.fail("measured again"))
    trial = load_scenario(SHORT).sample(0, 1)
    predictor, sensors = LIVE_PREDICTORS.get("kf-closed-loop").build(LiveSetup(SHORT, trial, 0))
    assert sensors is None
    np.testing.assert_allclose(predictor.cov, sigma)


def test_sigma_names_a_wrong_predictor_or_run():
    from xrdt.experiments.closed_loop_sigma import measure

    for args, msg in (
        (["--predictor", "oracle"], "must be atlas or kf"),
        (["--predictor", "kf", "--run", "somewhere"], "takes no --run"),
        ([], "needs --run"),
    ):
        res = CliRunner().invoke(app, ["sigma", *args])
        assert res.exit_code != 0 and msg in " ".join(res.output.split()), res.output
    with pytest.raises(ValueError, match="one of atlas, kf"):
        measure(None, predictor="oracle")
    with pytest.raises(ValueError, match="needs a run"):
        measure(None)
    with pytest.raises(ValueError, match="takes no run"):
        measure("somewhere", predictor="kf")
