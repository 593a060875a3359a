"""The VR-DT what-if service and the MR-DT decision on the hub, through a stock roslibpy client:
`/xrdt/whatif` answers with every strategy simulated from the live twin and ranked, a chosen
strategy becomes the planner's and `/xrdt/decision` says why, the overlays show it in place,
and bad choices are refused with the known names."""

from __future__ import annotations

import json
import time

import pytest
from twin_helpers import (
    OdomFeeder,
    Walkers,
    connect,
    goal_msg,
    recv_until,
    roslibpy,
    wait_for,
    ws_connect,
)

from xrdt.twin import auth
from xrdt.twin import messages as m
from xrdt.twin.config import HubConfig
from xrdt.twin.hub import HubThread


@pytest.fixture(scope="module")
def hub():
    cfg = HubConfig(port=0, scenario="corridor", seed=0, tick_process=False, insecure_local=True,
                    whatif={"rollouts": 4, "duration": 4.0})  # fmt: skip
    with HubThread(cfg) as h:
        yield h


def test_whatif_ranks_the_strategies_and_a_choice_becomes_the_decision(hub):
    ros = connect(hub.port)
    walkers = Walkers(ros).__enter__()
    try:
        feeder = OdomFeeder(ros, 1.0, 0.0).start()
        results: list[dict] = []
        decisions: list[dict] = []
        overlays: list[dict] = []
        roslibpy.Topic(ros, "/xrdt/whatif", "xrdt_msgs/msg/WhatIfResult").subscribe(results.append)
        roslibpy.Topic(ros, "/xrdt/decision", "xrdt_msgs/msg/Decision").subscribe(decisions.append)
        roslibpy.Topic(ros, "/xrdt/overlays", "xrdt_msgs/msg/OverlayArray").subscribe(
            overlays.append
        )
        goal = roslibpy.Topic(ros, "/xrdt/goal", "geometry_msgs/msg/PoseStamped")
        goal.advertise()
        time.sleep(0.3)
        goal.publish(roslibpy.Message(goal_msg(14.0, 0.0)))
        wait_for(lambda: hub.call(lambda: hub.hub._last_out is not None
                                  and len(hub.hub._last_out.track_ids) == 2), 10,
                 "the two people in the predictions")  # fmt: skip
        time.sleep(1.0)  # the Kalman filter settles on their velocities
        service = roslibpy.Service(ros, "/xrdt/whatif", "xrdt_msgs/srv/WhatIf")
        t0 = time.monotonic()
        answer = service.call(roslibpy.ServiceRequest({}), timeout=60)
        took = time.monotonic() - t0
        res = m.WhatIfResult.model_validate(dict(answer))
        ids = hub.call(lambda: list(hub.hub._last_out.track_ids))  # the hub's track ids
        names = [s.name for s in res.strategies]
        print(f"\nwhat-if: {len(names)} strategies × {res.rollouts} rollouts of {res.duration} s "
              f"in {res.wall_ms:.0f} ms (call {took:.1f} s)")  # fmt: skip
        for s in res.strategies:
            print(f"  {s.rank}. {s.name:10s} goal {s.time_to_goal.mean:5.2f} s "
                  f"[{s.time_to_goal.lo:.2f}, {s.time_to_goal.hi:.2f}]  min dist "
                  f"{s.min_distance.mean:.2f} m  contact {s.contact.mean:.2f}  people delay "
                  f"{s.people_delay.mean:.2f} s  score {s.score:.2f}")  # fmt: skip
        assert sorted(names) == ["follow", "pass_left", "pass_right", "yield"]
        assert [s.rank for s in res.strategies] == [1, 2, 3, 4]
        assert [s.score for s in res.strategies] == sorted(s.score for s in res.strategies)
        for s in res.strategies:
            for iv in (s.time_to_goal, s.min_distance, s.contact, s.people_delay):
                assert iv.lo <= iv.mean <= iv.hi
            assert s.person in ids and len(s.crossing) == 3 and len(s.path) >= 2
        wait_for(lambda: results, 5, "the result on /xrdt/whatif")
        assert results[-1]["strategies"][0]["name"] == names[0]
        # The operator chooses: the planner follows, and the decision says why.
        choice = roslibpy.Topic(ros, "/xrdt/strategy", "xrdt_msgs/msg/StrategyChoice")
        choice.advertise()
        time.sleep(0.2)
        choice.publish(roslibpy.Message({"name": "yield"}))
        # The what-if's own decision (for the strategy in force before) may arrive late: wait
        # for the one about the choice.
        wait_for(lambda: any(x["strategy"] == "yield" for x in decisions), 5, "the decision")
        d = m.Decision.model_validate([x for x in decisions if x["strategy"] == "yield"][-1])
        print(f"decision: {d.reasons.text}")
        assert d.strategy == "yield" and not d.auto
        assert d.reasons.person in ids and d.reasons.sigma == pytest.approx(0.05)
        assert "meets person" in d.reasons.text and "σ = 0.05" in d.reasons.text
        assert [a.name for a in d.alternatives] == names
        wait_for(lambda: hub.call(lambda: hub.hub.engine.strategy is not None
                                  and hub.hub.engine.strategy.name == "yield"), 5,
                 "the planner to follow yield")  # fmt: skip

        def shown() -> bool:  # the overlays of a tick after the choice
            ids = {o["id"]: o for o in overlays[-1]["overlays"]} if overlays else {}
            return (
                "decision/crossing" in ids
                and ids.get("whatif/yield", {}).get("color", {}).get("a") == 1.0
            )

        wait_for(shown, 5, "the decision in the overlays")
        ov = {o["id"]: o for o in overlays[-1]["overlays"]}
        assert ov["whatif/yield"]["color"]["a"] == 1.0  # chosen: highlighted
        assert ov["whatif/pass_left"]["color"]["a"] < 0.5  # rejected: faded
        assert ov["decision/crossing"]["text"].startswith("yield: person")
        feeder.stop()
    finally:
        walkers.__exit__()
        ros.close()


def test_an_unknown_strategy_is_refused_with_the_known_names(hub):
    hub.call(lambda: setattr(hub.hub.state, "strategy", "pass_left"))
    with ws_connect(f"ws://127.0.0.1:{hub.port}") as ws:
        ws.send(
            json.dumps({"op": "publish", "topic": "/xrdt/strategy", "msg": {"name": "teleport"}})
        )
        raw = recv_until(ws, lambda r: isinstance(r, str) and json.loads(r)["op"] == "status")
    msg = json.loads(raw)["msg"]
    assert "unknown strategy 'teleport'; known: pass_right, pass_left, yield, follow" in msg
    assert hub.call(lambda: hub.hub.state.strategy) == "pass_left"  # the choice stands


def test_who_may_ask_and_choose():
    viewer = auth.Identity("viewer", "v")
    headset = auth.Identity("headset", "h", "q1")
    operator = auth.Identity("operator", "o")
    assert auth.may_call(viewer, "/xrdt/whatif") is not None
    assert auth.may_call(headset, "/xrdt/whatif") is None
    assert auth.may_call(operator, "/xrdt/whatif") is None
    assert auth.may_publish(operator, "/xrdt/strategy", None, False) is None
    assert auth.may_publish(headset, "/xrdt/strategy", None, False) is not None
    assert auth.may_publish(headset, "/xrdt/strategy", None, True) is None
    assert auth.may_publish(viewer, "/xrdt/strategy", None, True) is not None


def test_whatif_without_a_goal_says_so(hub):
    ros = connect(hub.port)
    feeder = OdomFeeder(ros, 1.0, 0.0).start()  # a robot, so that the goal is what is missing
    try:
        wait_for(lambda: hub.call(lambda: bool(hub.hub.state.odom)), 10,
                 "the robot's odometry at the hub")  # fmt: skip
        hub.call(lambda: setattr(hub.hub.state, "goal", None))
        service = roslibpy.Service(ros, "/xrdt/whatif", "xrdt_msgs/srv/WhatIf")
        with pytest.raises(Exception, match="no goal"):
            service.call(roslibpy.ServiceRequest({}), timeout=10)
    finally:
        feeder.stop()
        ros.close()


def test_whatif_without_odometry_says_so():
    cfg = HubConfig(port=0, scenario="corridor", seed=0, tick_process=False, insecure_local=True)
    with HubThread(cfg) as h:
        ros = connect(h.port)
        try:
            service = roslibpy.Service(ros, "/xrdt/whatif", "xrdt_msgs/srv/WhatIf")
            with pytest.raises(Exception, match="no odometry yet"):
                service.call(roslibpy.ServiceRequest({}), timeout=10)
        finally:
            ros.close()
