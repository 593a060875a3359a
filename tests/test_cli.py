import json

from typer.testing import CliRunner

from xrdt import __version__
from xrdt.cli import app

runner = CliRunner()


def test_version_and_help():
    r = runner.invoke(app, ["--version"])
    assert r.exit_code == 0 and __version__ in r.output
    r = runner.invoke(app, ["--help"])
    assert r.exit_code == 0 and "demo" in r.output


def test_demo_writes_figure_and_metrics(tmp_path):
    r = runner.invoke(app, ["demo", "--out", str(tmp_path), "--seeds", "2"])
    assert r.exit_code == 0, r.output
    summary = json.loads((tmp_path / "demo.json").read_text())
    assert summary["outcome"] == "goal"
    dist = summary["distribution"]
    assert dist["seeds"] == [0, 1] and len(dist["robot_duration_s"]["values"]) == 2
    assert dist["robot_duration_s"]["values"][0] == summary["robot_duration_s"]
    lo, med, hi = (dist["robot_duration_s"][k] for k in ("min", "median", "max"))
    assert lo <= med <= hi and "over 2 seeds" in r.output
    assert summary["min_clearance_m"] > 0
    png = tmp_path / "demo.png"
    assert png.exists() and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (tmp_path / "demo.gif").read_bytes()[:6] == b"GIF89a"


def test_demo_unknown_method_is_a_clear_error(tmp_path):
    r = runner.invoke(app, ["demo", "--out", str(tmp_path), "--method", "teleport"])
    assert r.exit_code == 2
    assert "unknown planner 'teleport'" in r.output


def test_demo_from_a_config_file(tmp_path):
    from pathlib import Path

    from xrdt.experiments.config import DemoConfig, load_demo

    root = Path(__file__).resolve().parents[1]
    assert load_demo(root / "configs" / "demo.yaml") == DemoConfig()  # the shipped defaults
    f = tmp_path / "demo.yaml"
    f.write_text(
        "method: vanilla\npeds: 1\nseeds: 1\nsamples: 64\nanimate: false\nhuman_model: orca\n"
        "planner: {horizon: 20, cost_params: {pedestrian: {margin: 0.6}}}\n"
        "episode: {observation_noise: 0.0}\n"
    )
    r = runner.invoke(app, ["demo", "--config", str(f), "--out", str(tmp_path / "o")])
    assert r.exit_code == 0, r.output
    s = json.loads((tmp_path / "o" / "demo.json").read_text())
    assert (s["method"], s["peds"], s["samples"], s["human_model"]) == ("vanilla", 1, 64, "orca")
    assert s["config"]["planner"]["cost_params"]["pedestrian"]["margin"] == 0.6
    assert s["config"]["episode"]["observation_noise"] == 0.0
    assert not (tmp_path / "o" / "demo.gif").exists() and "distribution" not in s
    for bad, field in (
        ("planner: {num_sampels: 3}\n", "num_sampels"),
        ("predictor: oracle\n", "unknown predictor 'oracle'"),
        ("human_model: zombies\n", "unknown human model 'zombies'"),
        ("seeds: 0\n", "seeds"),
    ):
        f.write_text(bad)
        r = runner.invoke(app, ["demo", "--config", str(f), "--out", str(tmp_path / "o")])
        assert r.exit_code == 2 and field in r.output, r.output
    # without --atlas-run the pretrained run is used; a run folder that is not there is an error
    none = tmp_path / "no-run"
    r = runner.invoke(
        app, ["demo", "--predictor", "atlas", "--atlas-run", str(none), "--out", str(tmp_path)]
    )
    assert r.exit_code == 2 and "not found" in " ".join(r.output.split()), r.output


def test_unknown_robot_preset_is_a_clear_error(tmp_path):
    r = runner.invoke(app, ["demo", "--robot", "segway", "--out", str(tmp_path)])
    assert r.exit_code == 2 and "unknown robot 'segway'" in r.output, r.output
    r = runner.invoke(app, ["bench", "--robot", "segway", "--out", str(tmp_path), "--trials", "1"])
    assert r.exit_code == 2 and "unknown robot 'segway'" in r.output, r.output
