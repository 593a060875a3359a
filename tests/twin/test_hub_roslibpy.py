"""The hub against stock roslibpy clients (PyPI): the plan follows a new goal, estop holds and
releases, the watchdog stops the robot within 200 ms of stale odometry and of a missed
deadline, and HTTP answers."""

from __future__ import annotations

import json
import subprocess
import sys
import threading
import time
import urllib.request
from pathlib import Path

import numpy as np
import pytest
from twin_helpers import OdomFeeder, connect, drive, goal_msg, roslibpy, wait_for

from xrdt.twin.config import HubConfig
from xrdt.twin.hub import HubThread


def _end(plan: dict) -> np.ndarray:
    p = plan["poses"][-1]["pose"]["position"]
    return np.array([p["x"], p["y"]])


def test_plan_turns_toward_a_new_goal(hub):
    ros = connect(hub.port)
    try:
        feeder = OdomFeeder(ros, 5.0, 0.0).start()
        plans: list[dict] = []
        roslibpy.Topic(ros, "/xrdt/plan", "nav_msgs/msg/Path").subscribe(plans.append)
        goal = roslibpy.Topic(ros, "/xrdt/goal", "geometry_msgs/msg/PoseStamped")
        goal.advertise()
        time.sleep(0.3)
        goal.publish(roslibpy.Message(goal_msg(12.0, 0.0)))
        wait_for(lambda: plans and plans[-1]["poses"] and _end(plans[-1])[0] > 6.5, 5, "plan to A")
        n = len(plans)
        goal.publish(roslibpy.Message(goal_msg(0.0, 0.0)))
        b = np.array([0.0, 0.0])
        start = np.array([5.0, 0.0])
        wait_for(
            lambda: (
                len(plans) > n
                and plans[-1]["poses"]
                and np.linalg.norm(_end(plans[-1]) - b) < np.linalg.norm(start - b) - 1.0
            ),
            5,
            "the plan to turn towards B",
        )
        assert plans[-1]["header"]["frame_id"] == "map"
        assert len(plans[-1]["poses"]) == 41  # N + 1 states of the 40-step horizon
        feeder.stop()
    finally:
        ros.close()


def test_estop_holds_until_released(hub):
    ros = connect(hub.port)
    try:
        feeder, cmds = drive(ros)
        estop = roslibpy.Service(ros, "/xrdt/estop", "std_srvs/srv/SetBool")
        t_call = time.monotonic()
        res = estop.call(roslibpy.ServiceRequest({"data": True}), timeout=5)
        assert res["success"] is True
        wait_for(lambda: cmds[-1][0] > t_call and cmds[-1][1] == 0.0, 1, "a zero command")
        first_zero = next(t for t, v in cmds if t > t_call and v == 0.0)
        assert first_zero - t_call < 0.2
        time.sleep(0.5)  # held: every command since is zero
        assert all(v == 0.0 for t, v in cmds if t > first_zero)
        status = json.loads(urllib.request.urlopen(f"http://127.0.0.1:{hub.port}/status").read())
        assert status["estop"] is True and "estop" in status["watchdog"]["reasons"]
        estop.call(roslibpy.ServiceRequest({"data": False}), timeout=5)
        t_rel = time.monotonic()
        wait_for(lambda: cmds[-1][0] > t_rel and cmds[-1][1] > 0.0, 2, "driving again")
        feeder.stop()
    finally:
        ros.close()


def test_stale_odometry_stops_the_robot_within_200_ms(hub):
    """The robot stops publishing: zero velocity within 200 ms of its odometry turning 300 ms
    old; fresh odometry releases the hold."""
    ros = connect(hub.port)
    try:
        feeder, cmds = drive(ros)
        last = feeder.stop()
        wait_for(lambda: cmds[-1][0] > last and cmds[-1][1] == 0.0, 2, "a zero command")
        zero = next(t for t, v in cmds if t > last and v == 0.0)
        stale_at = last + 0.3
        assert zero - stale_at < 0.2, f"zero {1e3 * (zero - stale_at):.0f} ms after stale"
        # every command after the zero until fresh data is zero
        time.sleep(0.5)
        assert all(v == 0.0 for t, v in cmds if t >= zero)
        feeder.start()
        t_back = time.monotonic()
        wait_for(lambda: cmds[-1][0] > t_back and cmds[-1][1] > 0.0, 2, "recovery")
        feeder.stop()
    finally:
        ros.close()


def test_missed_deadlines_hold_and_never_queue():
    """Ticks that take longer than their deadline are counted and hold the robot; the tick
    schedule goes on at its rate instead of queueing the late ones."""
    cfg = HubConfig(port=0, deadline_ms=0.001, tick_process=False, insecure_local=True)
    with HubThread(cfg) as h:
        ros = connect(h.port)
        try:
            feeder = OdomFeeder(ros, 5.0, 0.0).start()
            states: list[dict] = []
            roslibpy.Topic(ros, "/xrdt/state", "xrdt_msgs/msg/TwinState").subscribe(states.append)
            goal = roslibpy.Topic(ros, "/xrdt/goal", "geometry_msgs/msg/PoseStamped")
            goal.advertise()
            time.sleep(0.3)
            goal.publish(roslibpy.Message(goal_msg(12.0, 0.0)))
            t0 = time.monotonic()
            time.sleep(2.0)
            n = len([s for s in states if s["goal"] is not None])
            feeder.stop()
        finally:
            ros.close()
        held = [s for s in states if s["goal"] is not None]
        assert held and all(s["command"] == [0.0, 0.0] for s in held)
        assert all("planning deadline missed" in s["watchdog"]["reasons"] for s in held)
        assert any(s["planned"][0] > 0 for s in held)  # the planner did want to drive
        assert held[-1]["deadline_misses"] >= len(held) - 1
        # 10 Hz over ~2 s: the late ticks were dropped, not queued up (at most 22; fewer on a
        # busy machine, whose ticks are slower still)
        assert 1 <= n <= 22, n
        assert time.monotonic() - t0 < 5


def test_http_health_status_schemas(hub):
    base = f"http://127.0.0.1:{hub.port}"
    health = json.loads(urllib.request.urlopen(base + "/health").read())
    assert health["ok"] is True
    status = json.loads(urllib.request.urlopen(base + "/status").read())
    for key in ("clients", "rates_hz", "tick_ms", "watchdog", "deadline_misses"):
        assert key in status
    schemas = json.loads(urllib.request.urlopen(base + "/schemas").read())
    for t in ("nav_msgs/msg/Odometry", "xrdt_msgs/msg/TwinState", "xrdt_msgs/msg/EyeGaze"):
        assert schemas[t]["type"] == "object"
    with pytest.raises(urllib.error.HTTPError) as err:
        urllib.request.urlopen(base + "/nothing")
    assert err.value.code == 404


def test_a_tracked_person_is_predicted_and_holds_when_unseen(hub):
    """A person on /people/tracked reaches the predictions; when they are no longer seen the
    robot holds once their observation turns 500 ms old, before they are dropped (forget_after);
    the latency of the hold is printed."""
    ros = connect(hub.port)
    try:
        preds: list[dict] = []
        states: list[tuple[float, dict]] = []
        roslibpy.Topic(ros, "/xrdt/predictions", "xrdt_msgs/msg/PredictionArray").subscribe(
            preds.append
        )
        roslibpy.Topic(ros, "/xrdt/state", "xrdt_msgs/msg/TwinState").subscribe(
            lambda s: states.append((time.monotonic(), s))
        )
        last = [0.0]
        tracked = roslibpy.Topic(ros, "/people/tracked", "xrdt_msgs/msg/TrackedPersonArray")
        tracked.advertise()
        stop = threading.Event()

        def walk() -> None:
            t0 = time.time()
            while not stop.is_set() and time.time() - t0 < 10:
                x = 10.0 - 1.0 * (time.time() - t0)
                tracked.publish(roslibpy.Message({"people": [
                    {"id": 7, "position": {"x": x, "y": 0.5, "z": 0.0}}
                ]}))  # fmt: skip
                last[0] = time.monotonic()
                time.sleep(0.1)

        th = threading.Thread(target=walk, daemon=True)
        th.start()
        wait_for(lambda: preds and len(preds[-1]["predictions"]) == 1, 5, "a prediction")
        time.sleep(1.0)
        stop.set()
        th.join()
        p = preds[-1]["predictions"][0]
        means = np.array(p["means"])
        assert means.shape == (40, 2)
        # walking towards -x at 1 m/s: the Kalman filter predicts that
        assert -1.3 < (means[-1, 0] - means[0, 0]) / (39 * p["dt"]) < -0.7
        assert abs(means[-1, 1] - 0.5) < 0.2
        unseen = last[0] + 0.5

        def held() -> bool:
            return any(
                t > unseen and any("unseen" in r for r in s["watchdog"]["reasons"])
                for t, s in states
            )

        wait_for(held, 5, "a hold for the unseen person")
        t_hold = next(
            t
            for t, s in states
            if t > unseen and any("unseen" in r for r in s["watchdog"]["reasons"])
        )
        # The hold must come while the person is still tracked (they are dropped 2 s after they
        # were last seen, below). How soon is a latency, printed, not asserted: it is 0.1-0.3 s
        # on a quiet machine (the states come at 10 Hz) and was 0.9 s once on a loaded CI one.
        print(f"hold {t_hold - unseen:.2f} s after the person's observation turned 0.5 s old")
        assert t_hold - unseen < 1.5
        wait_for(
            lambda: states[-1][0] > unseen + 2.0 and not states[-1][1]["people"], 5, "forgotten"
        )
    finally:
        ros.close()


def test_the_roslibpy_headset_example_streams_to_the_hub(hub):
    script = Path(__file__).parents[2] / "examples" / "roslibpy_headset.py"
    done = subprocess.run(
        [sys.executable, str(script), "--port", str(hub.port), "--seconds", "2"],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert "plan: " in done.stdout
    status = json.loads(urllib.request.urlopen(f"http://127.0.0.1:{hub.port}/status").read())
    assert status["messages"].get("/headset/quest1/pose", 0) > 0
    # the rates are of connected clients only: the example has gone
    assert "/headset/quest1/pose" not in status["rates_hz"] or any(
        "/headset/quest1/pose" in c["rates_hz"] for c in status["clients"]
    )


def test_one_wearer_and_the_others_tracked(hub):
    """`xrdt sim-headset --person 0`: person 0 streams a headset, the others reach the twin on
    /people/tracked."""
    from xrdt.twin.clients.sim_headset import run_sim_headsets

    run_sim_headsets(f"ws://127.0.0.1:{hub.port}", "corridor", 0, people=2, person=0, duration=2.0)
    status = json.loads(urllib.request.urlopen(f"http://127.0.0.1:{hub.port}/status").read())
    assert status["messages"].get("/headset/0/pose", 0) > 0
    assert status["messages"].get("/people/tracked", 0) > 0
