"""The chance constraint's calibration measure: counted-safe triples, events, bins, coverage and the
fitted per-axis scaling."""

import json
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from typer.testing import CliRunner

from xrdt.cli import app
from xrdt.experiments.calibration import (
    EDGES,
    episode_calibration,
    fit_scales,
    summarise_calibration,
)
from xrdt.prediction.residuals import ScaledCovariance
from xrdt.sim.episode import EpisodeResult, PlanRecord
from xrdt.types import Prediction

SHORT = str(Path(__file__).parents[1] / "fixtures" / "scenarios" / "short_corridor.yaml")
N, DT, R = 40, 0.1, 0.8


def _planner(sigma=0.05):
    cfg = SimpleNamespace(dt=DT, horizon=N, risk=SimpleNamespace(sigma=sigma))
    return SimpleNamespace(config=cfg, safety_radius=R, robot=SimpleNamespace(radius=0.5))


def _result(people, plans):
    T = len(people)
    return EpisodeResult(
        times=np.arange(T) * DT,
        robot=np.zeros((T, 3)),
        controls=np.zeros((T - 1, 2)),
        people=np.asarray(people, dtype=float),
        outcome="timeout",
        robot_radius=0.5,
        human_radius=0.3,
        goal=np.zeros(2),
        plan_ms=np.zeros(T - 1),
        plans=plans,
    )


def test_counted_safe_triples_and_their_events_are_counted_exactly():
    # One person walks along +x at 1 m/s; the prediction puts them 3 m further left (y = 3), so
    # every triple looks safe, but the plan drives through where they really are for 5 steps.
    T = N + 1
    truth = np.stack([np.arange(T) * DT, np.zeros(T)], 1)[:, None, :]  # (T, 1, 2)
    mean = truth[1:, 0] + np.array([0.0, 3.0])
    cov = np.broadcast_to(0.04 * np.eye(2), (N, 2, 2)).copy()
    plan = truth[1:, 0] + np.array([0.0, -2.0])  # 2 m from the person: no event ...
    plan[10:15] = truth[11:16, 0]  # ... except for these 5 steps
    rec = PlanRecord(0, plan, [0], mean[None], cov[None])
    c = episode_calibration(_result(truth, [rec]), _planner())
    assert sum(c["bins"]["n"]) == N
    assert sum(c["bins"]["events"]) == 5
    assert c["safe"]["0.05"] == {"n": N, "events": 5}
    assert c["expected_safe_events"] < 1e-3  # the model was sure
    # Nobody is inside the 95% ellipse: the prediction is 3 m off with σ = 0.2 m.
    assert sum(c["coverage"]["inside"]) == 0 and sum(c["coverage"]["n"]) == N
    s = summarise_calibration([c])
    assert s["violation_rate"] == pytest.approx(5 / N)
    assert s["episodes"] == 1 and len(s["reliability"]["n"]) == len(EDGES) - 1
    # Triples after the episode's end are not counted.
    short = _result(truth[:21], [rec])
    assert sum(episode_calibration(short, _planner())["bins"]["n"]) == 20
    # Episodes run at different, non-standard σ (a recalibration's picks) pool, each counted at
    # its own σ (this failed with a KeyError on the first real run).
    odd = episode_calibration(_result(truth, [rec]), _planner(0.0792))
    mixed = summarise_calibration(
        [odd, episode_calibration(_result(truth, [rec]), _planner(0.094))]
    )
    assert mixed["sigma"] is None and mixed["episodes"] == 2
    assert mixed["violation_rate"] == pytest.approx(5 / N)


def test_fitted_scales_recover_the_true_along_and_cross_variance_ratio():
    rng = np.random.default_rng(0)
    s2 = 0.01
    T = 400 + N + 1
    truth = np.stack([np.arange(T) * DT, np.zeros(T)], 1)[:, None, :]
    plans = []
    for step in range(0, 400, 2):
        e = rng.normal(0, 1, (N, 2)) * np.sqrt([4 * s2, 0.25 * s2])  # along x, cross y
        mean = truth[step + 1 : step + 1 + N, 0] - e
        cov = np.broadcast_to(s2 * np.eye(2), (N, 2, 2)).copy()
        plan = mean + np.array([0.0, 5.0])
        plans.append(PlanRecord(step, plan, [0], mean[None], cov[None]))
    c = episode_calibration(_result(truth, plans), _planner())
    sc = fit_scales([c])
    assert sc.shape == (N, 2)
    assert np.median(sc[:, 0]) == pytest.approx(4.0, rel=0.15)
    assert np.median(sc[:, 1]) == pytest.approx(0.25, rel=0.15)
    with pytest.raises(ValueError, match="no residuals"):
        fit_scales([episode_calibration(_result(truth, []), _planner())])


class _Walker:
    """A predictor stub: one person walking along +y with covariance diag(sx², sy²)."""

    def observe(self, stamp, positions, ego=None):
        self.p = np.asarray(positions[0], dtype=float)

    def track_ids(self):
        return [0]

    def predict(self, horizon, dt):
        steps = np.arange(1, horizon + 1)[:, None] * dt
        mean = (self.p + steps * np.array([0.0, 1.0]))[None]
        cov = np.broadcast_to(np.diag([0.01, 0.04]), (1, horizon, 2, 2)).copy()
        return Prediction(mean=mean, cov=cov)


def test_scaled_covariance_scales_along_and_across_the_walking_direction():
    scales = np.tile([[4.0, 0.5]], (N, 1))  # along ×4, cross ×0.5
    p = ScaledCovariance(_Walker(), scales)
    p.observe(0.0, {0: np.zeros(2)})
    cov = np.asarray(p.predict(N, DT).cov)[0]
    # Walking along +y: along-track is y (0.04 × 4), cross-track is x (0.01 × 0.5).
    np.testing.assert_allclose(cov[5], np.diag([0.005, 0.16]), atol=1e-12)
    with pytest.raises(ValueError, match="shape"):
        ScaledCovariance(_Walker(), np.ones(N))
    with pytest.raises(ValueError, match="positive"):
        ScaledCovariance(_Walker(), -scales)
    with pytest.raises(ValueError, match="cover"):
        p.predict(N + 1, DT)


@pytest.mark.slow
def test_xrdt_calibrate_writes_its_table_figures_and_scales(tmp_path):
    cfg = tmp_path / "cal.json"
    cfg.write_text(
        json.dumps(
            {
                "scenario": SHORT,
                "peds": 1,
                "predictors": ["kf"],
                "sigmas": [0.05],
                "trials": 1,
                "fit_trials": 1,
                "fit_sigmas": [0.05, 0.2],
                "samples": 64,
            }
        )
    )
    out = tmp_path / "o"
    r = CliRunner().invoke(app, ["calibrate", "--config", str(cfg), "--out", str(out)])
    assert r.exit_code == 0, r.output
    for f in (
        "calibration.json",
        "calibration.md",
        "reliability.png",
        "coverage.png",
        "scales.json",
        "recalibration.json",
    ):
        assert (out / f).is_file(), f
    res = json.loads((out / "calibration.json").read_text())
    variants = [(t["predictor"], t["variant"]) for t in res["table"]]
    assert variants[:2] == [("kf", "raw"), ("kf", "variance-scaled")]
    assert ("kf", "isotonic") in variants
    assert set(variants) <= {
        ("kf", "raw"),
        ("kf", "variance-scaled"),
        ("kf", "σ-calibrated"),
        ("kf", "isotonic"),
    }
    recal = json.loads((out / "recalibration.json").read_text())["kf"]
    assert 0 < recal["nominal"]["0.05"] < 1
    assert np.all(np.diff(recal["map"]["g"]) >= 0)  # the map is non-decreasing
    picked = json.loads((out / "nominal_sigma.json").read_text())["kf"]["0.05"]
    assert picked in (None, 0.05, 0.2)
    assert len(res["fit"]) == 2
    assert res["table"][0]["safe_triples"] > 0
    scales = json.loads((out / "scales.json").read_text())["kf"]
    assert len(scales) == 40 and all(a > 0 and c > 0 for a, c in scales)
    # Resumed: nothing runs again.
    r = CliRunner().invoke(app, ["calibrate", "--config", str(cfg), "--out", str(out)])
    assert r.exit_code == 0, r.output
    assert json.loads((out / "calibration.json").read_text())["trials_run"] == 0


def test_the_sigma_calibration_picks_the_largest_nominal_that_kept_its_promise():
    from xrdt.experiments.calibrate import pick_nominal

    def fit(rate, hi, coll=0, n=1000):
        return {
            "calibration": {"violation_rate": rate, "violation_ci95": [0.0, hi], "safe_triples": n},
            "collisions": coll,
        }

    fits = {
        0.05: fit(0.0, 0.0),
        0.1: fit(0.001, 0.004),
        0.3: fit(0.02, 0.06),
        0.5: fit(0.0, 0.0, 1),
    }
    assert pick_nominal(fits, 0.01) == 0.1  # 0.3's CI reaches past 0.01; 0.5 collided
    assert pick_nominal(fits, 0.1) == 0.3
    assert pick_nominal(fits, 0.001) == 0.05
    assert pick_nominal({0.05: fit(0.2, 0.3)}, 0.05) is None


def _fine(p, events, n):
    """A record with n triples at predicted p per entry and the given event counts."""
    from xrdt.experiments.calibration import FINE_EDGES

    nf = len(FINE_EDGES) - 1
    bn, bp, be = np.zeros(nf), np.zeros(nf), np.zeros(nf)
    for pi, ei, ni in zip(p, events, n, strict=True):
        i = int(np.searchsorted(FINE_EDGES, pi, side="right") - 1)
        bn[i] += ni
        bp[i] += pi * ni
        be[i] += ei
    return {"fine": {"n": bn.tolist(), "p_sum": bp.tolist(), "events": be.tolist()}}


def test_the_isotonic_recalibration_maps_predicted_to_observed_and_inverts_for_sigma():
    from xrdt.experiments.calibration import (
        fit_recalibration,
        recalibrate,
        recalibrated_nominal,
        recalibrated_reliability,
    )

    # The model says 1e-3, 0.01, 0.1, 0.4; events happen at 0, 0, 0.02 and 0.2 of those rates,
    # except a non-monotone blip at 0.01 that the isotonic fit pools with its neighbour.
    p = [1e-3, 0.01, 0.1, 0.4]
    n = [100_000, 20_000, 5_000, 1_000]
    ev = [0, 60, 10, 200]
    fit = fit_recalibration([_fine(p, ev, n)])
    g = np.asarray(fit["g"])
    assert np.all(np.diff(g) >= 0)
    assert g[0] == 0.0 and g[-1] == pytest.approx(0.2)
    assert g[1] == pytest.approx(g[2]) == pytest.approx(70 / 25_000)  # pooled
    assert recalibrate(np.array([0.4, 1.0]), fit).tolist() == pytest.approx([0.2, 0.2])
    # σ' for σ = 0.1: interpolated between the knots at 0.1 (g = 0.0028) and 0.4 (g = 0.2).
    expected = 0.1 + (0.1 - 70 / 25_000) / (0.2 - 70 / 25_000) * 0.3
    assert recalibrated_nominal(fit, 0.1) == pytest.approx(expected)
    # g never exceeds 0.5 in the data: the largest P observed, not an extrapolation.
    assert recalibrated_nominal(fit, 0.5) == pytest.approx(0.4)
    # On the fitting data the recalibrated reliability lies on the diagonal.
    rel = recalibrated_reliability([_fine(p, ev, n)], fit)
    have = np.asarray(rel["n"]) > 0
    pred = np.asarray(rel["predicted"])[have]
    obs = np.asarray(rel["observed"])[have]
    assert obs == pytest.approx(pred)
    with pytest.raises(ValueError, match="fine reliability bins"):
        fit_recalibration([{"bins": {}}])


def test_reliability_intervals_take_the_episode_as_the_unit():
    from xrdt.experiments.calibration import (
        _bootstrap_bins,
        bin_interval,
        on_diagonal,
        wilson_interval,
    )

    # 20 episodes of 1000 triples in one bin; all 6 events in 2 episodes (one close encounter
    # makes several): the episode bootstrap is wider than Wilson's interval over 20 000 triples.
    n = np.full((20, 1), 1000.0)
    e = np.zeros((20, 1))
    e[3, 0], e[11, 0] = 4, 2
    ((lo, hi),) = _bootstrap_bins(n, e)
    w_lo, w_hi = wilson_interval(6, 20_000)
    assert lo <= 6 / 20_000 <= hi and hi > w_hi
    rel = {
        "n": [20_000.0, 5_000.0],
        "events": [6.0, 0.0],
        "predicted": [1e-3, 1e-4],
        "ci95": [[lo, hi], [0.0, 0.0]],
    }
    # The union: the bootstrap where there are events, Wilson's upper bound where there are none.
    assert bin_interval(rel, 0) == (min(lo, w_lo), hi)
    assert bin_interval(rel, 1)[1] == pytest.approx(wilson_interval(0, 5_000)[1])
    # 1e-3 lies above the first bin's interval (observed 3e-4 with a CI up to ~7e-4), 1e-4 inside
    # the second's (no event in 5000 triples bounds it by ~7.7e-4).
    assert hi < 1e-3
    assert on_diagonal(rel) == (1, 2)


def test_calibration_settings_are_checked_before_anything_runs(tmp_path):
    from xrdt.experiments.calibrate import CalibrateConfig

    with pytest.raises(ValueError, match="fit_sigma"):
        CalibrateConfig(fit_sigma=0.07)
    with pytest.raises(ValueError, match="σ must lie"):
        CalibrateConfig(sigmas=[0.05, 1.5])
    with pytest.raises(ValueError, match="predictor"):
        CalibrateConfig(predictors=["oracle"])
    bad = tmp_path / "cal.yaml"
    bad.write_text("trials: 0\n")
    r = CliRunner().invoke(app, ["calibrate", "--config", str(bad), "--out", str(tmp_path / "o")])
    assert r.exit_code == 2 and "trials" in r.output


def test_the_shipped_calibration_configs_load():
    from xrdt.config_files import load_config
    from xrdt.experiments.calibrate import CalibrateConfig

    configs = sorted((Path(__file__).parents[2] / "configs").glob("calibrate_*.yaml"))
    assert len(configs) >= 3
    for f in configs:
        cfg = load_config(f, CalibrateConfig)
        assert cfg.fit_sigma in cfg.fit_sigmas, f
