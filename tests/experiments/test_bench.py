import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from xrdt.cli import app

SHORT = str(Path(__file__).parents[1] / "fixtures" / "scenarios" / "short_corridor.yaml")

runner = CliRunner()


@pytest.mark.slow
def test_two_trial_bench_end_to_end(tmp_path):
    # A short corridor (4 m, one person; a scenario file, as users write them) keeps it short.
    r = runner.invoke(
        app,
        [
            "bench",
            "--scenario",
            SHORT,
            "--peds",
            "1",
            "--trials",
            "2",
            "--methods",
            "vanilla",
            "--methods",
            "ha-mppi-xr",
            "--methods",
            "sh-mpc",
            "--out",
            str(tmp_path / "out"),
            "--workers",
            "1",  # in this process: the pool is tested with the sweeps
        ],
    )
    assert r.exit_code == 0, r.output
    tmp_path = tmp_path / "out"
    data = json.loads((tmp_path / "results.json").read_text())
    assert len(data["trials"]) == 6
    row = data["trials"][0]
    for key in (
        "robot_duration_s",
        "robot_speed_mps",
        "human_duration_s",
        "human_speed_mps",
        "min_distance_m",
        "min_clearance_m",
        "seed",
        "outcome",
        "spl",
        "min_ttc_s",
    ):
        assert key in row
    # Every method ran the same seeds.
    seeds = {
        m: sorted(t["seed"] for t in data["trials"] if t["method"] == m)
        for m in ("vanilla", "sh-mpc")
    }
    assert seeds["vanilla"] == seeds["sh-mpc"] == [0, 1]
    table = (tmp_path / "table.md").read_text()
    assert "HA-MPPI w/ XR-DT" in table and "p=" in table
    for f in ("boxplots.png", "paths_1ped.png", "vanilla_1ped.gif", "sh-mpc_1ped.gif"):
        assert (tmp_path / f).stat().st_size > 1000


def test_bench_rejects_bad_arguments(tmp_path):
    r = runner.invoke(app, ["bench", "--methods", "teleport", "--out", str(tmp_path)])
    assert r.exit_code == 2 and "unknown method" in r.output
    r = runner.invoke(app, ["bench", "--peds", "9", "--out", str(tmp_path)])
    assert r.exit_code == 2 and "asked for 9" in r.output
    r = runner.invoke(app, ["bench", "--scenario", "nowhere", "--out", str(tmp_path)])
    assert r.exit_code == 2 and "unknown scenario" in r.output


def test_bench_checks_its_output_and_workers_before_any_trial(tmp_path):
    f = tmp_path / "results.txt"
    f.write_text("not a folder")
    r = runner.invoke(app, ["bench", "--trials", "1", "--out", str(f)])
    assert r.exit_code == 2 and "exists and is not a folder" in " ".join(r.output.split())
    r = runner.invoke(app, ["bench", "--trials", "1", "--out", str(f / "sub")])
    assert r.exit_code == 2 and "is not writable" in " ".join(r.output.split())
    r = runner.invoke(app, ["bench", "--workers", "-1", "--out", str(tmp_path)])
    assert r.exit_code == 2 and "greater than or equal to 0" in r.output


def _row(method: str, seed: int, success: bool, duration: float) -> dict:
    from xrdt.experiments.bench import PAPER_METRICS

    row = {k: 1.0 for k, _ in PAPER_METRICS}
    row.update(
        {
            "method": method,
            "peds": 1,
            "seed": seed,
            "success": success,
            "collision": not success,
            "timeout": False,
            "robot_duration_s": duration,
            "min_clearance_m": 0.2,
            "spl": 0.9 if success else 0.0,
            "path_irregularity_rad": 0.1,
            "jerk_mps3": 1.0,
            "min_ttc_s": 2.0,
            "intrusion_1.2_share": 0.0,
        }
    )
    return row


def test_time_metrics_are_over_successful_trials_and_p_values_name_a_method_that_ran():
    from xrdt.experiments.bench import summarise, table_markdown

    rows = [_row("vanilla", k, True, 20.0 + k) for k in range(4)]
    # A planner that crashes after 2 s in half its trials must not look fast.
    rows += [_row("dra-mppi", k, k % 2 == 0, 30.0 + k if k % 2 == 0 else 2.0) for k in range(4)]
    s = summarise(rows)
    e = s["1"]["dra-mppi"]
    assert e["robot_duration_s"]["mean"] == pytest.approx(31.0)
    assert e["robot_duration_s"]["n"] == 2 and e["successes"] == 2
    assert e["human_duration_s"]["n"] == 4  # people's metrics over every trial
    assert e["reference"] == "dra-mppi"  # HA-MPPI w/ XR-DT did not run
    md = table_markdown(s)
    assert "against DRA-MPPI" in md and "HA-MPPI w/ XR-DT" not in md
    assert "over successful trials only" in md and "| 2/4 |" in md


def test_bench_from_an_experiment_file(tmp_path):
    from pathlib import Path

    from xrdt.experiments.config import load_experiment
    from xrdt.planning import MPPIConfig

    root = Path(__file__).resolve().parents[2]
    assert load_experiment(root / "configs" / "bench_table2.yaml").trials == 30
    assert MPPIConfig.from_file(root / "configs" / "planner_default.yaml") == MPPIConfig()
    # ... and spells every default out (a new setting is added to the file too).
    import yaml

    written = yaml.safe_load((root / "configs" / "planner_default.yaml").read_text())["planner"]
    assert written == MPPIConfig().model_dump(mode="json")
    f = tmp_path / "exp.yaml"
    f.write_text(
        "scenario: corridor\npeds: [1]\ntrials: 1\nmethods: [vanilla]\nsamples: 64\n"
        "episode: {actuation_noise: [0.0, 0.0], observation_noise: 0.0}\n"
        "planner: {horizon: 30}\n"
    )
    out = tmp_path / "out"
    r = runner.invoke(app, ["bench", "--config", str(f), "--out", str(out), "--no-animations"])
    assert r.exit_code == 0, r.output
    data = json.loads((out / "results.json").read_text())
    assert len(data["trials"]) == 1 and data["meta"]["samples"] == 64
    assert data["meta"]["episode"]["observation_noise"] == 0.0
    assert data["meta"]["planner"] == {"horizon": 30}
    f.write_text("trials: 0\n")
    r = runner.invoke(app, ["bench", "--config", str(f), "--out", str(out)])
    assert r.exit_code == 2 and "trials" in r.output


def test_planner_settings_reach_every_mppi_method_under_its_own():
    from xrdt.experiments.bench import BENCH_METHODS
    from xrdt.geometry import World

    settings = {"horizon": 20, "risk": {"sigma": 0.1}}
    ha = BENCH_METHODS.get("ha-mppi").planner(World.corridor(), 0, 64, settings)
    assert (ha.config.horizon, ha.config.num_samples, ha.config.risk.sigma) == (20, 64, 0.1)
    dra = BENCH_METHODS.get("dra-mppi").planner(World.corridor(), 0, 64, settings)
    # DRA-MPPI keeps its authors' K and its density samples; the shared settings merge in.
    assert (dra.config.num_samples, dra.config.risk.density_samples) == (400, 4000)
    assert (dra.config.horizon, dra.config.risk.sigma) == (20, 0.1)


def test_live_predictors_are_a_registry(tmp_path):
    from xrdt.experiments.predictors import LIVE_PREDICTORS, LiveSetup
    from xrdt.prediction import Predictor
    from xrdt.sim.scenario import load_scenario

    trial = load_scenario(SHORT).sample(0, 1)
    predictor, sensors = LIVE_PREDICTORS.get("kf").build(LiveSetup(SHORT, trial, 0))
    assert isinstance(predictor, Predictor) and sensors is None
    LIVE_PREDICTORS.get("atlas").check(None)  # the pretrained run, shipped in the package
    with pytest.raises(FileNotFoundError, match="missing"):
        LIVE_PREDICTORS.get("atlas-offline").check(tmp_path)
    with pytest.raises(ValueError, match="unknown predictor 'oracle'"):
        LIVE_PREDICTORS.get("oracle")


def test_the_atlas_kf_sigma_diagnostic_has_atlas_mean_and_the_kalman_spread():
    from xrdt.experiments.predictors import LIVE_PREDICTORS, LiveSetup
    from xrdt.sim.crowds import CROWDS
    from xrdt.sim.scenario import load_scenario
    from xrdt.sim.walks import kalman_residual_covariance

    trial = load_scenario(SHORT).sample(0, 1)
    setup = LiveSetup(SHORT, trial, 0)
    atlas, sensors = LIVE_PREDICTORS.get("atlas").build(setup)
    diag, diag_sensors = LIVE_PREDICTORS.get("atlas-kf-sigma").build(setup)
    assert sensors is not None and diag_sensors is not None
    crowd = CROWDS.get("social_force")(trial.walkers, trial.world)
    for k in range(25):  # a full ATLAS history and then some
        ego = sensors(crowd, None)
        pos = {i: p for i, p in enumerate(crowd.pos)}
        atlas.observe(0.1 * k, pos, ego)
        diag.observe(0.1 * k, pos, ego)
        crowd.step(0.1)
    a, d = atlas.predict(40, 0.1), diag.predict(40, 0.1)
    np.testing.assert_allclose(d.mean, a.mean)
    sigma = kalman_residual_covariance(SHORT)
    tr = np.trace(np.asarray(d.cov)[0], axis1=-2, axis2=-1)
    np.testing.assert_allclose(tr, np.trace(sigma[:40], axis1=1, axis2=2), rtol=1e-9)
