import json

import numpy as np
import pytest
from typer.testing import CliRunner

from xrdt.cli import app
from xrdt.data.recording import read_session
from xrdt.data.sync import synchronise
from xrdt.data.windows import make_windows
from xrdt.sim.sensing import CEILING, FLOOR, PERSON
from xrdt.sim.synthetic import SynthConfig, gaze_lead_estimate, generate_session

CFG = SynthConfig(session_minutes=0.5, scenarios=["corridor", "t_junction"])


def test_session_in_the_recording_schema_and_windowable(tmp_path):
    info = generate_session(tmp_path / "a.mcap", "a", CFG, seed=1)
    s = read_session(tmp_path / "a.mcap")
    assert s.problems == [] and s.metadata.synthetic
    n = info["frames"]
    assert len(s.messages["/headset/pose"]) == n == len(s.frames["/headset/segmentation"])
    seg = np.stack([f.data for f in s.frames["/headset/segmentation"]])
    assert seg.shape[1:] == (CFG.height, CFG.width)
    counts = np.bincount(seg.ravel(), minlength=6)
    assert counts[FLOOR] > 0 and counts[CEILING] > 0 and counts[PERSON] > 0
    people = sum(len(m.people) for m in s.messages["/headset/keypoints"])
    assert people > 0
    ws = make_windows(synchronise(s))
    assert len(ws) > 0 and ws.P_mask.any() and ws.G_mask.any()


def test_same_seed_same_session(tmp_path):
    generate_session(tmp_path / "a.mcap", "a", CFG, seed=5)
    generate_session(tmp_path / "b.mcap", "a", CFG, seed=5)
    generate_session(tmp_path / "c.mcap", "a", CFG, seed=6)
    a, b, c = (read_session(tmp_path / f"{x}.mcap") for x in "abc")
    assert a.messages["/headset/gaze"] == b.messages["/headset/gaze"]
    assert a.messages["/headset/pose"] != c.messages["/headset/pose"]


def test_gaze_leads_heading_by_about_the_configured_lag(tmp_path):
    """Measured here (seeds 2, 3): 0.4, 0.7 / 1.2, 0.6 / 1.2, 1.2 s for a configured lead of
    0.5 / 1.0 / 1.5 s; two 1-minute sessions per setting (2-minute sessions: 0.4, 0.5 / 1.0,
    0.9 / 1.2, 1.1 s, at twice the test's time)."""
    est = {}
    for lead in (0.5, 1.0, 1.5):
        cfg = SynthConfig(session_minutes=1.0, scenarios=["t_junction"], gaze_lead=lead)
        vals = []
        for seed in (2, 3):
            generate_session(tmp_path / "g.mcap", "g", cfg, seed=seed)
            vals.append(gaze_lead_estimate(tmp_path / "g.mcap"))
        est[lead] = float(np.mean(vals))
    assert est[0.5] < est[1.0] < est[1.5]
    for lead, value in est.items():
        assert value == pytest.approx(lead, abs=0.35)


def test_synth_cli(tmp_path):
    r = CliRunner().invoke(
        app, ["synth", "--hours", "0.02", "--session-minutes", "0.4", "--out", str(tmp_path)]
    )
    assert r.exit_code == 0, r.output
    info = json.loads((tmp_path / "synth.json").read_text())
    assert info["sessions"] == 3 and info["realtime_factor"] > 1
    splits = json.loads((tmp_path / "splits.json").read_text())
    assert sorted(splits["train"] + splits["val"] + splits["test"]) == [
        f"synth_{i:05d}" for i in range(3)
    ]


def test_room_scenario_renders_doors_and_obstacles(tmp_path):
    from xrdt.sim.sensing import DOOR, OBSTACLE

    generate_session(
        tmp_path / "r.mcap", "r", SynthConfig(session_minutes=0.3, scenarios=["room"]), seed=1
    )
    seg = np.stack(
        [f.data for f in read_session(tmp_path / "r.mcap").frames["/headset/segmentation"]]
    )
    counts = np.bincount(seg.ravel(), minlength=6)
    assert counts[DOOR] > 0 and counts[OBSTACLE] > 0
