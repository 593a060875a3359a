"""The hub's MCAP recording: `xrdt replay` reproduces every recorded plan and command exactly,
and a hub killed with SIGKILL leaves every complete chunk readable (and replayable)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
import urllib.request

from twin_helpers import OdomFeeder, connect, goal_msg, roslibpy, wait_for

from xrdt.twin.clients.live import free_port
from xrdt.twin.config import HubConfig
from xrdt.twin.hub import HubThread
from xrdt.twin.record import read_recording
from xrdt.twin.replay import replay_recording


def _drive(port: int, seconds: float) -> None:
    """A robot, a walking tracked person and a goal, for `seconds`."""
    ros = connect(port)
    try:
        feeder = OdomFeeder(ros, 2.0, 0.0).start()
        tracked = roslibpy.Topic(ros, "/people/tracked", "xrdt_msgs/msg/TrackedPersonArray")
        tracked.advertise()
        goal = roslibpy.Topic(ros, "/xrdt/goal", "geometry_msgs/msg/PoseStamped")
        goal.advertise()
        time.sleep(0.3)
        goal.publish(roslibpy.Message(goal_msg(12.0, 0.0)))
        t0 = time.time()
        while time.time() - t0 < seconds:
            x = 9.0 - 1.2 * (time.time() - t0)
            tracked.publish(roslibpy.Message({"people": [
                {"id": 1, "position": {"x": x, "y": 0.4, "z": 0.0}}
            ]}))  # fmt: skip
            time.sleep(0.1)
        feeder.stop()
    finally:
        ros.close()


def test_replay_reproduces_plans_and_commands_exactly(tmp_path):
    rec = tmp_path / "hub.mcap"
    with HubThread(HubConfig(port=0, tick_process=False, insecure_local=True), record=rec) as h:
        _drive(h.port, 3.0)
    report = replay_recording(rec)
    assert report.exact, report.summary()
    assert report.ticks >= 25 and report.planned_ticks >= 15, report.summary()
    assert report.max_plan_diff == 0.0 and report.max_command_diff == 0.0
    # The comparison can fail: another planner seed moves the plans.
    other = replay_recording(rec, override={"seed": 1})
    assert not other.exact and other.max_plan_diff > 1e-3, other.summary()


def test_a_sigkilled_hub_leaves_every_complete_chunk(tmp_path):
    port = free_port()
    rec = tmp_path / "killed.mcap"
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    cfg = tmp_path / "hub.yaml"
    # the recording is under test, not the tick process
    cfg.write_text("tick_process: false\ninsecure_local: true\n")
    cmd = [sys.executable, "-m", "xrdt", "serve", "--port", str(port), "--record", str(rec),
           "--config", str(cfg)]  # fmt: skip
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
    try:

        def up() -> bool:
            try:
                return urllib.request.urlopen(f"http://127.0.0.1:{port}/health").status == 200
            except OSError:
                return False

        wait_for(up, 90, "the hub to listen")
        th = threading.Thread(target=_drive, args=(port, 4.0), daemon=True)
        th.start()
        time.sleep(3.0)
        t_kill = time.time()
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=10)
        th.join(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
    r = read_recording(rec)
    assert r.truncated  # no summary: the writer never finished
    damaged = [p for p in r.problems if "damaged" in p]
    assert not damaged, damaged
    ticks = [x for x in r.records if x.direction == "event" and x.data["kind"] == "tick"]
    assert ticks, r.problems
    # Chunks close every second: at most about a second before the kill is lost.
    assert t_kill - ticks[-1].t < 1.5, t_kill - ticks[-1].t
    assert any(x.topic == "/robot/odom" for x in r.records)
    report = replay_recording(rec)
    assert report.exact, report.summary()
