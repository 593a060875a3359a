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


def _stands(pos: np.ndarray) -> np.ndarray:
    return np.linalg.norm(np.diff(pos, axis=0), axis=1) == 0.0


def test_a_dwell_keeps_the_wearer_standing_at_the_goal_looking_around():
    """With dwell (lo, hi) each walk goes on after the wearer arrives: they stand still for lo..hi
    seconds while the others walk on, and look around (their gaze is not led by a walking
    direction they no longer have); without one, a walk ends on arrival."""
    from xrdt.sim.synthetic import _fixations, _walk

    lo, hi = 2.0, 4.0
    cfg = SynthConfig(scenarios=["corridor"], dwell=(lo, hi))
    rng = np.random.default_rng(3)
    for _ in range(3):
        w = _walk("corridor", cfg, rng)
        me = w.pos[:, 0]
        still = _stands(me)
        first = int(np.argmax(still))
        assert still.any() and still[first:].all()  # once arrived, the wearer stays
        assert lo * cfg.hz - 1 <= len(still) - first <= hi * cfg.hz + 1
        assert not _stands(w.pos[first:, 1:].reshape(len(me) - first, -1)).all()
        wall = np.array([[0.0, 5.0], [10.0, -5.0]])
        targets, distract = _fixations(me, w.pos[:, 1:], wall, cfg, rng)
        dwell_targets = targets[first + 1 :]
        # Not at the wearer's own feet (the undefined direction a led gaze would give there).
        assert np.linalg.norm(dwell_targets - me[-1], axis=1).min() > 0.5
        assert distract[first + 1 :].all()
    walks = [_walk("corridor", CFG, np.random.default_rng(s)) for s in range(3)]
    assert not any(_stands(w.pos[:, 0]).any() for w in walks)


def test_a_dwell_range_is_checked():
    with pytest.raises(ValueError, match="dwell"):
        SynthConfig(dwell=(3.0, 1.0))
    with pytest.raises(ValueError, match="dwell"):
        SynthConfig(dwell=(-1.0, 1.0))


def test_synth_cli_names_a_bad_dwell(tmp_path):
    r = CliRunner().invoke(app, ["synth", "--dwell", "5", "2", "--out", str(tmp_path)])
    assert r.exit_code != 0
    assert "dwell must be 0 <= min <= max" in " ".join(r.output.split())
    assert not list(tmp_path.glob("*.mcap"))
