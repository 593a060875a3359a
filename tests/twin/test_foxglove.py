"""The Foxglove view: foxglove-sdk's WebSocket server carries the twin's scene, transform and
metrics (read here as a Foxglove client reads them: the foxglove.sdk.v1 subprotocol, binary
message frames, Foxglove's protobuf schemas); the recording holds the same channels with the same
schemas; the layout in docs/ is the one the code makes; the static render draws the recording."""

from __future__ import annotations

import json
import struct
import time
from pathlib import Path

import pytest
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from mcap.reader import make_reader
from PIL import Image
from twin_helpers import OdomFeeder, goal_msg, roslibpy
from websockets.sync.client import connect

from xrdt.twin.clients.live import free_port
from xrdt.twin.config import HubConfig
from xrdt.twin.foxglove_render import read_view, render
from xrdt.twin.foxglove_view import ELLIPSE_EVERY, METRICS, SCENE, TF, layout
from xrdt.twin.hub import HubThread
from xrdt.twin.record import read_recording

ROOT = Path(__file__).resolve().parents[2]
PERSON = {"people": [{"id": 7, "position": {"x": 3.0, "y": 0.4, "z": 0.0},
                      "velocity": {"x": -0.8, "y": 0.0, "z": 0.0}}]}  # fmt: skip


def _tracked(t: float) -> dict:
    stamp = {"sec": int(t), "nanosec": int((t % 1) * 1e9)}
    return {"header": {"stamp": stamp, "frame_id": "map"}, **PERSON}


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """A hub with the Foxglove view on, a robot, a tracked person and a goal; yields the scene,
    transform and metrics messages a Foxglove client received, and the recording."""
    rec = tmp_path_factory.mktemp("fox") / "hub.mcap"
    fport = free_port()
    cfg = HubConfig(port=0, tick_process=False, insecure_local=True, foxglove_port=fport, peds=0)
    got: dict[str, list[bytes]] = {SCENE: [], TF: [], METRICS: []}
    with HubThread(cfg, record=rec) as h:
        ros = roslibpy.Ros(host="127.0.0.1", port=h.port)
        ros.run(timeout=20)
        feeder = OdomFeeder(ros, 0.0, 0.0).start()
        people = roslibpy.Topic(ros, "/people/tracked", "xrdt_msgs/msg/TrackedPersonArray")
        people.advertise()
        goal = roslibpy.Topic(ros, "/xrdt/goal", "geometry_msgs/msg/PoseStamped")
        goal.publish(roslibpy.Message(goal_msg(6.0, 0.0)))
        with connect(f"ws://127.0.0.1:{fport}", subprotocols=["foxglove.sdk.v1"]) as ws:
            info = json.loads(ws.recv(timeout=10))
            assert info["op"] == "serverInfo"
            # As Foxglove's app does: subscribe to each wanted topic's channel as it is
            # advertised, and again when it is re-advertised under a new id; an error status
            # (a channel gone between its advertisement and our subscription) is printed.
            subscribed: dict[str, int] = {}  # topic -> the channel id subscribed to
            sub_topic: dict[int, str] = {}  # subscription id -> topic
            t_end = time.monotonic() + 20
            while time.monotonic() < t_end and min(len(v) for v in got.values()) < 10:
                people.publish(roslibpy.Message(_tracked(time.time())))
                try:
                    frame = ws.recv(timeout=0.1)
                except TimeoutError:
                    continue
                if isinstance(frame, str):
                    op = json.loads(frame)
                    if op["op"] == "advertise":
                        subs = []
                        for c in op["channels"]:
                            if c["topic"] in got and subscribed.get(c["topic"]) != c["id"]:
                                sid = len(sub_topic)
                                subs.append({"id": sid, "channelId": c["id"]})
                                sub_topic[sid], subscribed[c["topic"]] = c["topic"], c["id"]
                        if subs:
                            ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
                    elif op["op"] == "status" and op.get("level", 0) >= 2:
                        print(f"Foxglove server error: {op['message']}")
                    continue
                if frame[0] == 0x01:  # message data: opcode, subscription id, log time, payload
                    sid, _ = struct.unpack_from("<IQ", frame, 1)
                    got[sub_topic[sid]].append(bytes(frame[13:]))
        feeder.stop()
        ros.close()
    return got, rec


def test_a_foxglove_client_gets_the_scene_transform_and_metrics(recorded):
    got, _ = recorded
    assert all(len(v) >= 10 for v in got.values()), {k: len(v) for k, v in got.items()}
    scene = SceneUpdate()
    scene.ParseFromString(got[SCENE][-1])
    ents = {e.id: e for e in scene.entities}
    assert set(ents) == {"world", "robot", "people", "lost", "predictions", "plan"}
    assert all(e.frame_id == "map" for e in ents.values())
    assert len(ents["world"].lines) > 0  # the corridor's walls
    assert len(ents["people"].cylinders) == 1
    p = ents["people"].cylinders[0].pose.position
    assert abs(p.y - 0.4) < 1e-6 and 0.0 < p.x <= 3.0
    plan = [ln for ln in ents["plan"].lines if ln.thickness > 0.05]
    N = HubConfig().mppi_config().horizon
    assert len(plan) == 1 and len(plan[0].points) == N + 1  # the nominal plan
    assert 10 <= len(ents["plan"].lines) - 1 <= 40  # the thinned sampled rollouts
    # the predicted mean path and 2σ ellipses of the person (every 5th step and the last)
    ellipses = {*range(ELLIPSE_EVERY - 1, N, ELLIPSE_EVERY), N - 1}
    assert len(ents["predictions"].lines) == 1 + len(ellipses)
    tf = FrameTransforms()
    tf.ParseFromString(got[TF][-1])
    (t,) = tf.transforms
    assert (t.parent_frame_id, t.child_frame_id) == ("map", "base_link")
    metrics = [json.loads(m) for m in got[METRICS]]
    # a tick may hold (v = 0) on a loaded machine; the robot drove in some
    assert max(x["v"] for x in metrics) > 0 and 0 <= metrics[-1]["risk_max"] <= 1
    assert 0 < metrics[-1]["min_distance"] < 4.0


def test_the_recording_has_the_same_channels_and_schemas_and_still_replays(recorded):
    got, rec = recorded
    with open(rec, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None
    by_topic = {c.topic: (c, summary.schemas[c.schema_id]) for c in summary.channels.values()}
    for topic, name, enc in [(SCENE, "foxglove.SceneUpdate", "protobuf"),
                             (TF, "foxglove.FrameTransforms", "protobuf"),
                             (METRICS, "xrdt.Metrics", "json")]:  # fmt: skip
        ch, schema = by_topic[topic]
        assert (schema.name, ch.message_encoding) == (name, enc)
        assert ch.metadata["direction"] == "view"
    with open(rec, "rb") as f:
        scenes = [m for _, _, m in make_reader(f).iter_messages(topics=[SCENE])]
    assert len(scenes) >= len(got[SCENE])
    s = SceneUpdate()
    s.ParseFromString(scenes[-1].data)
    assert {e.id for e in s.entities} == {"world", "robot", "people", "lost", "predictions", "plan"}
    r = read_recording(rec)  # the view channels are not data: the reader skips them
    assert not r.problems and all(x.topic not in (SCENE, TF, METRICS) for x in r.records)


def test_the_static_render_draws_the_recorded_scene(recorded, tmp_path):
    _, rec = recorded
    scenes, _ = read_view(rec)
    # The last scene with a plan and a predicted person (on a loaded machine the first ticks
    # may hold, with nothing planned yet).
    drawn = [t for t, sc in scenes
             if all(any(len(ln.points) for ln in e.lines) for e in sc.entities
                    if e.id in ("plan", "predictions"))]  # fmt: skip
    assert drawn, "no recorded scene has a plan and a prediction"
    png = render(rec, tmp_path / "scene.png", at=drawn[-1] - scenes[0][0])
    img = Image.open(png).convert("RGB")
    px = img.load()
    w, h = img.size
    # The plan's blue (0.12, 0.47, 0.71) and the person's orange are drawn.
    blue = sum(1 for x in range(0, w, 2) for y in range(0, h, 2) if px[x, y] == (31, 120, 181))

    def is_orange(c: tuple[int, int, int]) -> bool:
        return abs(c[0] - 255) < 8 and abs(c[1] - 128) < 20 and c[2] < 40

    orange = sum(1 for x in range(0, w, 2) for y in range(0, h, 2) if is_orange(px[x, y]))
    assert blue > 20 and orange > 20, (blue, orange)


def test_the_layout_in_docs_is_the_one_the_code_makes():
    doc = json.loads((ROOT / "docs" / "foxglove_layout.json").read_text())
    assert doc == json.loads(layout().to_json()), "run `xrdt foxglove-layout` to update docs/"
    text = json.dumps(doc)
    assert SCENE in text and f"{METRICS}.risk_max" in text


def test_the_view_channels_are_advertised_before_the_first_tick_and_subscribable_at_once():
    """The channels exist before the server starts, so a client that connects before any tick
    gets all three advertised on connecting and its subscription is never refused (foxglove-sdk
    records a channel advertised while a client is connected only after sending it)."""
    from xrdt.twin.foxglove_view import FoxgloveServer, ViewMessage, view_channels

    server = FoxgloveServer("127.0.0.1", 0)
    try:
        with connect(f"ws://127.0.0.1:{server.port}", subprotocols=["foxglove.sdk.v1"]) as ws:
            assert json.loads(ws.recv(timeout=10))["op"] == "serverInfo"
            adv = json.loads(ws.recv(timeout=10))
            assert adv["op"] == "advertise"
            ids = {c["topic"]: c["id"] for c in adv["channels"]}
            assert set(ids) == {SCENE, TF, METRICS}
            subs = [{"id": i, "channelId": ids[t]} for i, t in enumerate((SCENE, TF, METRICS))]
            ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
            got: set[int] = set()
            t_end = time.monotonic() + 10
            while time.monotonic() < t_end and len(got) < 3:
                server.log([ViewMessage(*spec, b"{}") for spec in view_channels()], time.time())
                try:
                    frame = ws.recv(timeout=0.1)
                except TimeoutError:
                    continue
                assert not isinstance(frame, str) or json.loads(frame)["op"] != "status", frame
                if isinstance(frame, bytes) and frame[0] == 0x01:
                    got.add(struct.unpack_from("<I", frame, 1)[0])
            assert got == {0, 1, 2}
    finally:
        server.close()
