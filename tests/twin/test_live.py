"""`xrdt live`: hub, sim robot and sim headsets as separate processes on loopback run an
episode with the in-process one's outcome, and its recording replays exactly."""

from __future__ import annotations

import io
from pathlib import Path

from rich.console import Console

from xrdt.data.recording import read_session
from xrdt.data.sync import synchronise
from xrdt.twin.clients.live import run_live
from xrdt.twin.record import export_sessions, read_recording
from xrdt.twin.replay import replay_recording

SHORT = str(Path(__file__).parents[1] / "fixtures" / "scenarios" / "short_hall.yaml")


def test_live_episode_matches_in_process_and_replays(tmp_path):
    out = io.StringIO()
    rows = run_live(SHORT, 1, [0], "ha-mppi-xr", tmp_path, True, 0, Console(file=out, width=200))
    net = next(r for r in rows if r["transport"] == "network")
    local = next(r for r in rows if r["transport"] == "in process")
    # The same outcome, and no contact on the network either. How close the two episodes come
    # depends on when each process starts and how busy the machine is (the person starts
    # walking once their process has connected): the network episode's minimum distance was
    # 1.79 to 1.92 m in runs here, the in-process one's 2.20 m. The exact claim is the replay
    # below: the recorded inputs give the recorded ticks.
    assert net["outcome"] == local["outcome"] == "goal", out.getvalue()
    assert not net["collision"] and net["min_clearance_m"] > 0, out.getvalue()
    print(f"\nnetwork vs in process: robot {net['robot_duration_s']:.2f} vs "
          f"{local['robot_duration_s']:.2f} s, min distance {net['min_distance_m']:.2f} vs "
          f"{local['min_distance_m']:.2f} m")  # fmt: skip
    # Hub, robot, headsets and this test share two cores here: a few late ticks may happen
    # (each is counted and held; benchmarks/hub.py measures them on a quiet machine).
    assert net["deadline_misses"] <= 0.05 * net["ticks"], net
    assert "network" in out.getvalue() and "in process" in out.getvalue()
    rec = read_recording(net["recording"])
    topics = {r.topic for r in rec.records if r.direction == "in"}
    for t in ("pose", "gaze", "keypoints", "segmentation", "camera_info"):
        assert f"/headset/0/{t}" in topics
    assert {"/robot/odom", "/xrdt/goal"} <= topics
    report = replay_recording(net["recording"])
    assert report.exact and report.planned_ticks > 20, report.summary()
    # The headset's streams, exported in the data pipeline's schema, synchronise onto 10 Hz.
    (session_file,) = export_sessions(net["recording"], tmp_path / "sessions")
    session = read_session(session_file)
    assert not session.problems
    synced = synchronise(session)
    assert len(synced.t) > 50 and synced.pose_valid.mean() > 0.95
    assert (synced.frame_index >= 0).mean() > 0.95 and (synced.keypoint_index >= 0).mean() > 0.95
