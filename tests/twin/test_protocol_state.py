"""Units of the twin: message models, op parsing and encoding, clock offsets and sampling of
streams at tick times, the watchdog's reasons."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from xrdt.twin import messages as m
from xrdt.twin import protocol as proto
from xrdt.twin.config import WatchdogConfig
from xrdt.twin.state import ClockModel, PersonStream, TwinState
from xrdt.twin.watchdog import hold_reasons


def test_time_and_quaternion_round_trip():
    for t in (0.0, 1.5, 1234567.123456789):
        assert abs(m.Time.of(t).to_sec() - t) < 1e-6
    assert m.Time.model_validate({"secs": 3, "nsecs": 5}).to_sec() == pytest.approx(3 + 5e-9)
    for yaw in (-3.0, -1.0, 0.0, 0.7, 3.1):
        assert m.Quaternion.of_yaw(yaw).yaw() == pytest.approx(yaw)
        q = m.Quaternion.of_yaw(yaw, 0.3)
        assert q.yaw() == pytest.approx(yaw) and q.pitch() == pytest.approx(0.3)
    for bad in ({"w": 0}, {"x": 0, "y": 0, "z": 0, "w": 0}, {"w": 1.05}, {"x": 0.5, "w": 0.5}):
        with pytest.raises(ValueError, match="unit quaternion"):
            m.Quaternion.model_validate(bad)
    with pytest.raises(ValueError, match="less than or equal"):
        m.Quaternion.model_validate({"w": 1e200})


def test_short_type_names_and_schemas():
    assert m.normalise_type("nav_msgs/Odometry") == "nav_msgs/msg/Odometry"
    schemas = m.json_schemas()
    assert set(schemas) == set(m.SCHEMAS)
    assert proto.topic_type("/headset/quest_1/pose") == ("geometry_msgs/msg/PoseStamped", "headset")
    assert proto.topic_type("/headset/../pose") is None
    assert proto.headset_id("/headset/7/gaze") == "7"


@pytest.mark.parametrize(
    ("raw", "needle"),
    [
        ("", "malformed JSON"),
        ('{"op": "publish", "topic": "/a", "msg": {"x": Infinity}}', "Infinity"),
        ('{"op": 3}', "no 'op'"),
        ('{"op": "subscribe", "topic": "/x", "throttle_rate": -1}', "throttle_rate"),
        ('{"op": "fragment", "data": "a", "num": 0, "total": 0}', "total"),
    ],
)
def test_parse_names_the_problem(raw, needle):
    with pytest.raises(proto.ProtocolError, match=needle):
        proto.parse(raw)


def test_validate_names_the_field():
    with pytest.raises(proto.ProtocolError, match=r"pose\.pose\.position\.x"):
        proto.validate_msg(
            "nav_msgs/msg/Odometry", {"pose": {"pose": {"position": {"x": "a"}}}}, "publish"
        )
    with pytest.raises(proto.ProtocolError, match="mono8 image"):
        proto.validate_msg(
            "sensor_msgs/msg/Image",
            {"height": 2, "width": 2, "step": 2, "data": "AAAA"},
            "publish",
        )
    img = m.Image.of(np.arange(6, dtype=np.uint8).reshape(2, 3), 1.0)
    back = proto.validate_msg("sensor_msgs/msg/Image", img.model_dump(), "x")
    assert isinstance(back, m.Image)
    assert back.pixels().tolist() == [[0, 1, 2], [3, 4, 5]]


def test_encodings_round_trip():
    msg = {"a": list(range(300)), "s": "ü"}
    text = proto.png_decode(proto.png_encode(json.dumps(msg)), 1 << 20)
    assert json.loads(text) == msg
    frames = proto.encode_publish("/t", msg, "none", 100, seq=4)
    assert len(frames) > 5
    r = proto.Reassembly(max_bytes=1 << 20)
    outs = [r.add(proto.parse(f)) for f in frames]  # type: ignore[arg-type]
    assert outs[:-1] == [None] * (len(frames) - 1)
    assert json.loads(outs[-1])["msg"] == msg
    small = proto.Reassembly(max_bytes=150)
    with pytest.raises(proto.ProtocolError, match="exceeds"):
        for f in frames:
            small.add(proto.parse(f))  # type: ignore[arg-type]


def test_clock_offset_and_out_of_order_samples():
    c = ClockModel()
    # the sender's clock runs 100 s behind; latencies of 5-20 ms
    for k, lat in enumerate([0.005, 0.02, 0.006, 0.007, 0.3, 0.005]):
        t = 1000.0 + 0.1 * k
        hub_t = c.add(t - 100.0, t + lat)
    assert c.offset == pytest.approx(100.0065, abs=1e-3)
    assert hub_t <= 1000.5 + 0.005 + 1e-9
    assert c.add(0.0, 5.0) == 5.0  # no sender stamp: the receive time
    s = PersonStream("tracked")
    s.add(1.0, 0.0, 0.0)
    s.add(1.1, 0.1, 0.0)
    s.add(1.05, 9.0, 9.0)  # older than the newest: ignored
    p, age = s.at(1.05, 0.2)
    assert p == pytest.approx([0.05, 0.0]) and age == pytest.approx(-0.05)
    p, _ = s.at(1.2, 0.2)
    assert p == pytest.approx([0.2, 0.0])  # extrapolated
    p, _ = s.at(2.0, 0.2)
    assert p == pytest.approx([0.3, 0.0])  # at most 0.2 s ahead


def _odom(t: float, x: float, v: float = 0.0, w: float = 0.0):
    return m.Odometry.model_validate(
        {
            "header": {"stamp": m.Time.of(t).model_dump()},
            "pose": {"pose": {"position": {"x": x}}},
            "twist": {"twist": {"linear": {"x": v}, "angular": {"z": w}}},
        }
    )


def test_snapshot_carries_the_robot_forward_and_keeps_lost_people():
    st = TwinState(max_extrapolation=0.2)
    st.ingest("/robot/odom", "r", _odom(10.0, 1.0, v=1.0), receive=10.0)
    snap = st.snapshot(10.1)
    assert snap.robot is not None and snap.robot[0] == pytest.approx(1.1)
    arc = TwinState()
    arc.ingest("/robot/odom", "r", _odom(10.0, 0.0, v=1.0, w=math.pi), receive=10.0)
    r = arc.snapshot(10.1).robot
    assert r is not None and np.hypot(r[0], r[1]) == pytest.approx(
        2 * math.sin(math.pi * 0.05) / math.pi, rel=1e-6
    )
    people = m.TrackedPersonArray.model_validate(
        {"header": {"stamp": m.Time.of(10.0).model_dump()},
         "people": [{"id": 4, "position": {"x": 3.0, "y": 1.0}}]}
    )  # fmt: skip
    st.ingest("/people/tracked", "t", people, receive=10.0)
    snap = st.snapshot(10.2)
    assert list(snap.people) == [0] and snap.sources[0] == "tracked" and not snap.lost
    cfg = WatchdogConfig()
    assert hold_reasons(snap, cfg) == []  # no goal needed to be fresh
    late = st.snapshot(10.6, commit=False)
    assert late.people == {} and list(late.lost) == [0]  # unseen for 600 ms: lost
    assert any("odometry 600 ms old" in x for x in hold_reasons(late, cfg))
    # Never forgotten on a timer: a minute later they are still lost, their region grown.
    snaps = [st.snapshot(10.0 + k) for k in range(1, 61)]
    assert all(list(s.lost) == [0] for s in snaps)
    assert snaps[-1].lost[0].cells > snaps[0].lost[0].cells
    assert st.tick == 62  # commit=False numbered nothing


def test_operator_loss_and_estop_hold():
    st = TwinState()
    st.ingest("/robot/odom", "r", _odom(1.0, 0.0), receive=1.0)
    goal = m.PoseStamped.model_validate({"pose": {"position": {"x": 5.0}}})
    st.ingest("/xrdt/goal", "op", goal, receive=1.0)
    cfg = WatchdogConfig()
    assert hold_reasons(st.snapshot(1.05), cfg) == []
    st.client_left("someone-else")
    assert hold_reasons(st.snapshot(1.05), cfg) == []
    st.client_left("op")
    assert hold_reasons(st.snapshot(1.05), cfg) == ["operator disconnected"]
    st.ingest("/xrdt/goal", "op2", goal, receive=1.06)
    st.set_estop(True)
    assert hold_reasons(st.snapshot(1.1), cfg) == ["estop"]


@pytest.mark.parametrize("held", [False, True])
def test_tick_messages_have_their_models_layouts(held):
    """The hand-built overlays (and every other tick message) are exactly what their pydantic
    models validate and dump: the headsets' layout is the schema's."""
    from xrdt.twin.state import Snapshot
    from xrdt.twin.tick import TickOutput, overlays_msg, plan_msg, predictions_msg, state_msg

    rng = np.random.default_rng(0)
    H, N = 3, 40
    a = rng.normal(size=(H, N, 2, 2)) * 0.2
    out = TickOutput(
        tick=7, t=1.7e9, planned=np.array([0.4, -0.1]), plan=rng.normal(size=(N + 1, 3)),
        track_ids=[0, 2, 5], mean=rng.normal(size=(H, N, 2)), cov=a @ np.swapaxes(a, -1, -2),
        risk=[0.0, 0.01, 0.2], status="planning", compute_ms=12.0,
    )  # fmt: skip
    snap = Snapshot(
        tick=7, t=1.7e9, robot=np.array([1.0, 2.0, 0.3, 0.5, 0.1]), robot_age=0.02,
        people={i: rng.normal(size=2) for i in (0, 2, 5)}, ages={i: 0.05 for i in (0, 2, 5)},
        sources={i: f"headset/h{i}" for i in (0, 2, 5)}, sent={i: 1.7e9 for i in (0, 2, 5)},
        ego={}, goal=np.array([16.0, 0.0]), estop=False, operator_lost=False,
    )  # fmt: skip
    ov = overlays_msg(out, snap, 0.5, held)
    assert m.OverlayArray.model_validate(ov).model_dump() == ov
    kinds = [o["kind"] for o in ov["overlays"]]
    assert kinds == ["path", "box"] + ["path", "ellipse"] * H + ["label"]
    assert ov["overlays"][-1]["text"] == ("HOLD" if held else "planning")
    ell = ov["overlays"][3]
    lam = np.linalg.eigvalsh(out.cov[0, -1])
    assert ell["size"]["x"] == pytest.approx(2 * math.sqrt(lam[1]))
    assert json.loads(json.dumps(ov)) == ov
    for msg, model in (
        (plan_msg(out, 0.1), m.Path),
        (predictions_msg(out, 0.1), m.PredictionArray),
        (state_msg(out, snap, out.planned, [], 12.0, 0), m.TwinState),
    ):
        assert model.model_validate(msg).model_dump() == msg
