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
