"""Hostile and broken input that once stopped the twin: a zero quaternion, a huge goal, CBOR
values JSON lacks, a flood of new people, many connections, a tick that raises. Each is refused
with a reason, leaves no state behind, and the hub goes on planning or holds saying why."""

from __future__ import annotations

import contextlib
import json
import time
import urllib.request
from pathlib import Path

import cbor2
import pytest
from twin_helpers import OdomFeeder, connect, drive, goal_msg, roslibpy, wait_for, ws_connect
from websockets.exceptions import InvalidStatus

from xrdt.twin.config import HubConfig
from xrdt.twin.hub import HubThread


@pytest.fixture(scope="module")
def h():
    cfg = HubConfig(port=0, scenario="corridor", seed=0, peds=0, tick_process=False,
                    insecure_local=True, max_connections=12, max_people_per_client=8,
                    max_people=12)  # fmt: skip
    with HubThread(cfg) as hub:
        yield hub


def _status(h) -> dict:
    return json.loads(urllib.request.urlopen(f"http://127.0.0.1:{h.port}/status").read())


def _reply(ws, op_id: str, timeout: float = 5.0) -> str:
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        op = json.loads(ws.recv(timeout=max(0.01, t_end - time.monotonic())))
        if op.get("op") == "status" and op.get("id") == op_id:
            return op["msg"]
    raise AssertionError(f"no status for {op_id}")


def _forget_everyone(h) -> None:
    """Let every person of a test turn lost (0.5 s unseen), then clear them as an operator."""
    time.sleep(0.8)
    h.call(lambda: h.hub.state.clear_lost(None, time.time(), "test"))


def _driving(h):
    """A roslibpy robot at (2, 0) with a goal ahead, seen being driven; (ros, feeder, cmds)."""
    ros = connect(h.port)
    feeder, cmds = drive(ros, (12.0, 0.0), start=(2.0, 0.0), timeout=10.0)
    return ros, feeder, cmds


def test_a_zero_quaternion_is_refused_and_planning_goes_on(h):
    ros, feeder, cmds = _driving(h)
    try:
        with ws_connect(f"ws://127.0.0.1:{h.port}") as ws:
            for i, q in enumerate(({"w": 0}, {"x": 0, "y": 0, "z": 0, "w": 0}, {"w": 1e200})):
                msg = {"header": {"frame_id": "map"}, "pose": {"orientation": q}}
                ws.send(json.dumps({"op": "publish", "topic": "/headset/q/pose", "msg": msg,
                                    "id": f"q{i}"}))  # fmt: skip
                why = _reply(ws, f"q{i}")
                print(f"\nzero/absurd quaternion {q}: {why}")
                assert "orientation" in why and "internal error" not in why
        assert "headset/q" not in h.call(lambda: set(h.hub.state.people))
        n = len(cmds)
        wait_for(lambda: len(cmds) > n + 10, 5, "ten more commands")
        assert cmds[-1][1] > 0.2  # still driving, towards the same goal
        st = _status(h)
        assert st["internal_errors"] == 0 and st["watchdog"]["state"] == "ok"
    finally:
        feeder.stop()
        ros.close()


def test_a_goal_outside_the_world_is_refused_and_the_old_one_kept(h):
    ros, feeder, cmds = _driving(h)
    try:
        before = h.call(lambda: h.hub.state.goal.copy())
        with ws_connect(f"ws://127.0.0.1:{h.port}") as ws:
            for i, x in enumerate((1e308, 5e4, -100.0)):
                msg = goal_msg(x, 0.0)
                ws.send(json.dumps({"op": "publish", "topic": "/xrdt/goal", "msg": msg,
                                    "id": f"g{i}"}))  # fmt: skip
                why = _reply(ws, f"g{i}")
                print(f"\ngoal x = {x:g}: {why}")
                assert ("outside the world's bounds" in why) or ("less than or equal" in why)
        assert (h.call(lambda: h.hub.state.goal) == before).all()
        n = len(cmds)
        wait_for(lambda: len(cmds) > n + 10, 5, "ten more commands")
        assert cmds[-1][1] > 0.2
        assert _status(h)["internal_errors"] == 0
    finally:
        feeder.stop()
        ros.close()


def test_a_tick_that_raises_holds_the_robot_saying_why(h):
    ros, feeder, cmds = _driving(h)
    engine = h.hub.engine
    real = engine.step

    def broken(snap):
        raise RuntimeError("planner exploded")

    try:
        h.call(lambda: setattr(engine, "step", broken))
        wait_for(lambda: _status(h)["watchdog"]["state"] == "hold", 5, "a hold")
        st = _status(h)
        print(f"\na tick that raises: {st['watchdog']}")
        assert any("planner exploded" in r for r in st["watchdog"]["reasons"])
        time.sleep(0.3)
        assert cmds[-1][1] == 0.0
        h.call(lambda: setattr(engine, "step", real))
        wait_for(lambda: cmds[-1][1] > 0.2, 5, "driving again once ticks succeed")
    finally:
        h.call(lambda: setattr(engine, "step", real))
        feeder.stop()
        ros.close()


def test_cbor_values_json_lacks_are_re_serialised_for_json_subscribers(h):
    url = f"ws://127.0.0.1:{h.port}"
    errors = _status(h)["internal_errors"]
    with ws_connect(url) as sub, ws_connect(url) as pub:
        sub.send(json.dumps({"op": "subscribe", "topic": "/people/tracked"}))
        time.sleep(0.2)
        people = {"header": {"frame_id": b"map"},
                  "people": [{"id": 1, "position": {"x": 3.0, "y": 0.2}}]}  # fmt: skip
        pub.send(cbor2.dumps({"op": "publish", "topic": "/people/tracked", "msg": people}))
        t_end = time.monotonic() + 5
        got = None
        while time.monotonic() < t_end and got is None:
            op = json.loads(sub.recv(timeout=5))
            if op.get("op") == "publish":
                got = op["msg"]
        assert got is not None and got["header"]["frame_id"] == "map"
        assert got["people"][0]["position"]["x"] == 3.0
    assert _status(h)["internal_errors"] == errors
    _forget_everyone(h)


def test_new_people_beyond_the_caps_are_refused_whole(h):
    with ws_connect(f"ws://127.0.0.1:{h.port}") as ws:
        people = [{"id": 100 + i, "position": {"x": 1.0 + 0.1 * i, "y": 0.0}} for i in range(9)]
        ws.send(json.dumps({"op": "publish", "topic": "/people/tracked",
                            "msg": {"people": people}, "id": "many"}))  # fmt: skip
        why = _reply(ws, "many")
        print(f"\n9 new people from one client (cap 8): {why}")
        assert "at most 8 people" in why
        keys = {f"tracked/{p['id']}" for p in people}
        assert not keys & h.call(lambda: set(h.hub.state.people))
        ws.send(json.dumps({"op": "publish", "topic": "/people/tracked",
                            "msg": {"people": people[:8]}, "id": "eight"}))  # fmt: skip
        wait_for(lambda: len(h.call(lambda: h.hub.state.people)) >= 8, 5, "eight people")
    _forget_everyone(h)


def test_connections_beyond_the_cap_are_refused_with_503(h):
    from xrdt.twin.clients.blocking import connect as plain

    opened = []
    try:
        refused = None
        for _ in range(20):
            try:
                opened.append(plain(f"ws://127.0.0.1:{h.port}", open_timeout=5))
            except InvalidStatus as exc:
                refused = exc.response.status_code
                break
        print(f"\n{len(opened)} connections open, the next refused with HTTP {refused}")
        assert refused == 503 and len(opened) <= 12
        assert _status(h)["refused_connections"] >= 1
    finally:
        for ws in opened:
            ws.close()


def test_the_rates_are_of_the_last_seconds_of_connected_clients(h):
    ros = connect(h.port)
    feeder = OdomFeeder(ros, 0.0, 0.0).start()  # 50 Hz
    try:
        time.sleep(6.0)
        st = _status(h)
        rate = st["rates_hz"]["/robot/odom"]
        print(f"\n/robot/odom at 50 Hz: /status says {rate:.1f} Hz over {st['rate_window_s']} s")
        assert 35.0 < rate < 55.0
        mine = [c for c in st["clients"] if "/robot/odom" in c["rates_hz"]]
        assert len(mine) == 1
    finally:
        feeder.stop()
        ros.close()
    wait_for(lambda: "/robot/odom" not in _status(h)["rates_hz"], 5, "the rate gone with it")


def test_rosapi_answers_roslibpy(h):
    ros = connect(h.port)
    try:
        topics = ros.get_topics()
        print(f"\nroslibpy get_topics(): {topics}")
        assert "/xrdt/state" in topics and "/robot/cmd_vel" in topics
        assert ros.get_topic_type("/xrdt/state") == "xrdt_msgs/msg/TwinState"
        assert "/xrdt/clear_lost" in ros.get_services()
        assert ros.get_nodes() == ["/xrdt_hub"]
    finally:
        ros.close()


def test_the_sim_robot_stops_on_its_own_when_commands_stop(h):
    import threading

    from xrdt.twin.clients.sim_robot import run_sim_robot

    url = f"ws://127.0.0.1:{h.port}"
    t = threading.Thread(target=run_sim_robot, args=(url,), kwargs={"start": (1.0, 0.0, 0.0),
                         "duration": 12.0}, daemon=True)  # fmt: skip
    ros = connect(h.port)
    odom: list[tuple[float, float]] = []
    roslibpy.Topic(ros, "/robot/odom", "nav_msgs/msg/Odometry").subscribe(
        lambda m: odom.append((time.monotonic(), m["twist"]["twist"]["linear"]["x"]))
    )
    goal = roslibpy.Topic(ros, "/xrdt/goal", "geometry_msgs/msg/PoseStamped")
    goal.advertise()
    t.start()
    hub = h.hub
    real_publish = hub.publish
    try:
        wait_for(lambda: bool(odom), 20, "odometry")
        goal.publish(roslibpy.Message(goal_msg(12.0, 0.0)))
        wait_for(lambda: odom[-1][1] > 0.3, 10, "the sim robot driving")

        def mute(topic, msg, tt):  # the hub's commands stop (a stalled planner, a lost link)
            if topic != "/robot/cmd_vel":
                real_publish(topic, msg, tt)

        h.call(lambda: setattr(hub, "publish", mute))
        t_mute = time.monotonic()
        wait_for(lambda: odom[-1][1] == 0.0, 3, "the sim robot to stop by itself")
        print(f"\nthe sim robot stopped {odom[-1][0] - t_mute:.2f} s after the commands stopped")
    finally:
        h.call(lambda: setattr(hub, "publish", real_publish))
        ros.close()
        t.join(timeout=30)


def test_sim_headset_with_a_token_refuses_more_than_one_person():
    from typer.testing import CliRunner

    from xrdt.cli import app

    res = CliRunner().invoke(app, ["sim-headset", "--people", "2", "--url", "ws://127.0.0.1:9",
                                   "--token", "xrdt_x"])  # fmt: skip
    assert res.exit_code != 0
    assert "one `xrdt sim-headset --person I` per person" in " ".join(res.output.split())


def test_a_400_digit_stamp_and_a_1e200_gaze_are_refused_not_internal_errors(h):
    errors = _status(h)["internal_errors"]
    with ws_connect(f"ws://127.0.0.1:{h.port}") as ws:
        huge = {"header": {"stamp": {"sec": 10**400, "nanosec": 0}}, "pose": {}}
        gaze = {"direction": {"x": 1e200, "y": 0.0, "z": 0.0}}
        for i, (topic, msg) in enumerate((("/headset/g/pose", huge), ("/headset/g/gaze", gaze))):
            ws.send(json.dumps({"op": "publish", "topic": topic, "msg": msg, "id": f"h{i}"}))
            why = _reply(ws, f"h{i}")
            print(f"\n{topic}: {why}")
            assert "less than or equal" in why and "internal error" not in why
    assert _status(h)["internal_errors"] == errors


def test_status_ops_only_after_set_level():
    """roslibpy has no handler for `status` and raised on each: a client gets them only once
    it asks (rosbridge v2's set_level)."""
    from xrdt.twin.clients.blocking import connect as plain

    cfg = HubConfig(port=0, peds=0, tick_process=False, insecure_local=True)
    with HubThread(cfg) as hub, plain(f"ws://127.0.0.1:{hub.port}") as ws:
        bad = json.dumps({"op": "publish", "topic": "/robot/odom", "msg": {"x": 1}, "id": "b"})
        ws.send(bad)
        ws.send(json.dumps({"op": "call_service", "service": "/rosapi/nodes", "id": "n"}))
        first = json.loads(ws.recv(timeout=5))
        assert first["op"] == "service_response"  # no status op came before the answer
        ws.send(json.dumps({"op": "set_level", "level": "error"}))
        ws.send(bad)
        assert json.loads(ws.recv(timeout=5))["op"] == "status"
        assert (
            json.loads(urllib.request.urlopen(f"http://127.0.0.1:{hub.port}/status").read())[
                "bad_messages"
            ]
            == 2
        )


def test_many_clients_of_one_role_share_its_budget():
    """Three clients at their own limit each: the role's budget (and the total) holds them."""
    from xrdt.twin.clients.blocking import connect as plain

    cfg = HubConfig(port=0, peds=0, tick_process=False, insecure_local=True,
                    rate_limit=1e6, rate_burst=1e6, role_rate_limit=300.0,
                    total_rate_limit=1e6)  # fmt: skip
    msg = json.dumps({"op": "subscribe", "topic": "/xrdt/state", "throttle_rate": 100000})
    with HubThread(cfg) as hub:
        socks = [plain(f"ws://127.0.0.1:{hub.port}") for _ in range(3)]
        try:
            for ws in socks:
                ws.send(json.dumps({"op": "set_level", "level": "error"}))
            t0 = time.monotonic()
            for _ in range(400):
                for ws in socks:
                    ws.send(msg)
            elapsed = time.monotonic() - t0
            time.sleep(0.5)
            limited = 0
            for ws in socks:
                with contextlib.suppress(TimeoutError):
                    while True:
                        op = json.loads(ws.recv(timeout=0.5))
                        limited += op.get("op") == "status" and "role local" in op.get("msg", "")
        finally:
            for ws in socks:
                ws.close()
    print(f"\n1200 ops from 3 clients of one role in {elapsed:.2f} s: {limited} over its budget")
    # No client is over its own limit (10⁶/s) nor all over the total: only the role's budget
    # (300/s, a burst of 300) refuses, and 1200 sent at once cannot all fit in it.
    assert limited > 0


def test_wrong_input_to_the_new_ops_and_services_is_named(h):
    errors = _status(h)["internal_errors"]
    with ws_connect(f"ws://127.0.0.1:{h.port}") as ws:
        ws.send(json.dumps({"op": "set_level", "level": "loud", "id": "l"}))
        assert "set_level: level 'loud' is not one of" in _reply(ws, "l")
        calls = {
            "c1": ("/xrdt/clear_lost", {"ids": [424242]}, "not lost: 424242"),
            "c2": ("/xrdt/clear_lost", {"ids": "all"}, "ids"),
            "c3": ("/rosapi/topic_type", {"name": "/x"}, 'args must be {"topic"'),
            "c4": ("/rosapi/params", {}, "unknown rosapi service '/rosapi/params'"),
        }
        for cid, (service, args, why) in calls.items():
            ws.send(json.dumps({"op": "call_service", "service": service, "args": args,
                                "id": cid}))  # fmt: skip
            t_end = time.monotonic() + 5
            answer = None
            while answer is None and time.monotonic() < t_end:
                op = json.loads(ws.recv(timeout=5))
                if op.get("op") == "service_response" and op.get("id") == cid:
                    answer = op
            print(f"\n{service} {args}: {answer}")
            assert answer is not None and answer["result"] is False, (cid, answer)
            assert why in str(answer["values"]), (cid, answer)
    assert _status(h)["internal_errors"] == errors


def test_wrong_arguments_of_the_new_client_options_are_named():
    from xrdt.twin.clients.sim_headset import run_sim_headsets
    from xrdt.twin.clients.sim_robot import run_sim_robot
    from xrdt.twin.clients.vanish import vanish_drill

    url = "ws://127.0.0.1:9"
    with pytest.raises(ValueError, match="--others 'some': one of tracked, none"):
        run_sim_headsets(url, people=2, person=0, others="some")
    with pytest.raises(ValueError, match="--tracker streams every person"):
        run_sim_headsets(url, people=2, person=0, tracker=True)
    with pytest.raises(ValueError, match="cmd_timeout must be positive"):
        run_sim_robot(url, cmd_timeout=0.0)
    with pytest.raises(ValueError, match="variant 'fast': one of headsets"):
        vanish_drill(Path("unused"), "fast")
