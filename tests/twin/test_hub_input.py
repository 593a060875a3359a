"""Bad input: every malformed, wrong or oversize message, and a flood, gets a rosbridge
`status` error naming the problem on that connection; the connection stays usable and another
client (stock roslibpy) is unaffected. A slow subscriber loses its own oldest messages."""

from __future__ import annotations

import json
import socket
import time
import urllib.request

import pytest
from twin_helpers import OdomFeeder, connect, recv_until, roslibpy, wait_for, ws_connect

from xrdt.twin.config import HubConfig
from xrdt.twin.hub import HubThread

ODOM_OK = {"pose": {"pose": {"position": {"x": 1.0, "y": 0.0, "z": 0.0}}}}
BAD = [
    ("{not json", "malformed JSON"),
    ("[1, 2]", "must be a JSON object"),
    ('{"id": "a"}', "no 'op'"),
    ('{"op": "dance"}', "unknown op 'dance'"),
    ('{"op": "subscribe"}', "field topic"),
    ('{"op": "subscribe", "topic": "/xrdt/plan", "compression": "zip"}', "compression 'zip'"),
    ('{"op": "publish", "topic": "/robot/odom", "msg": {"pose": 3}}', "field pose"),
    (
        '{"op": "publish", "topic": "/robot/odom", "msg": {"pose": {"pose": {"position": {"x": NaN'
        "}}}}}",
        "NaN",
    ),
    ('{"op": "publish", "topic": "/robot/odom", "msg": {"bogus": 1}}', "bogus"),
    ('{"op": "publish", "topic": "/xrdt/plan", "msg": {}}', "published by the hub only"),
    ('{"op": "publish", "topic": "/chatter", "msg": {}}', "advertise the topic"),
    ('{"op": "advertise", "topic": "/robot/odom", "type": "std_msgs/String"}', "unknown message"),
    ('{"op": "advertise", "topic": "/robot/odom", "type": "geometry_msgs/Twist"}', "carries"),
    ('{"op": "call_service", "service": "/nope"}', "unknown service"),
    ('{"op": "call_service", "service": "/xrdt/estop", "args": {"data": "x"}}', "field data"),
    ('{"op": "fragment", "id": "f", "data": "{", "num": 3, "total": 2}', "out of range"),
    ('{"op": "png", "data": "!!"}', "png op"),
    (
        '{"op": "publish", "topic": "/headset/1/gaze", "msg": {"direction": {"x": 2.0}}}',
        "unit vector",
    ),
]


@pytest.fixture(scope="module")
def small_hub():
    cfg = HubConfig(
        port=0,
        max_message_bytes=4096,
        rate_limit=50,
        rate_burst=50,
        tick_process=False,
        insecure_local=True,
    )
    with HubThread(cfg) as h:
        yield h


def _status(ws) -> str:
    raw = recv_until(ws, lambda r: isinstance(r, str) and json.loads(r)["op"] == "status")
    return json.loads(raw)["msg"]


def test_every_bad_message_is_answered_and_the_connection_lives(small_hub):
    ros = connect(small_hub.port)  # a stock client beside the bad one
    try:
        feeder = OdomFeeder(ros, 5.0, 0.0).start()
        got: list[dict] = []
        roslibpy.Topic(ros, "/xrdt/state", "xrdt_msgs/msg/TwinState").subscribe(got.append)
        with ws_connect(f"ws://127.0.0.1:{small_hub.port}") as ws:
            for raw, expect in BAD:
                ws.send(raw)
                msg = _status(ws)
                assert expect.lower() in msg.lower(), (raw, msg)
                time.sleep(0.025)  # under the rate limit
            ws.send("x" * 5000)
            assert "exceeds the limit of 4096" in _status(ws)
            ws.send(b"\xff\x00garbage")
            assert "malformed cbor" in _status(ws).lower()
            # still usable: a good subscription delivers
            ws.send(json.dumps({"op": "subscribe", "topic": "/xrdt/state"}))
            recv_until(ws, lambda r: json.loads(r)["op"] == "publish")
        n = len(got)
        wait_for(lambda: len(got) > n + 3, 3, "the stock client still receiving")
        status = json.loads(
            __import__("urllib.request")
            .request.urlopen(f"http://127.0.0.1:{small_hub.port}/status")
            .read()
        )
        assert status["internal_errors"] == 0
        assert status["bad_messages"] >= len(BAD) + 2
        feeder.stop()
    finally:
        ros.close()


def test_a_flood_is_limited_per_client(small_hub):
    with ws_connect(f"ws://127.0.0.1:{small_hub.port}") as ws:
        ws.send(json.dumps({"op": "advertise", "topic": "/robot/odom",
                            "type": "nav_msgs/msg/Odometry"}))  # fmt: skip
        for _ in range(200):
            ws.send(json.dumps({"op": "publish", "topic": "/robot/odom", "msg": ODOM_OK}))
        limited = 0
        t0 = time.monotonic()
        while time.monotonic() - t0 < 3:
            try:
                op = json.loads(ws.recv(timeout=0.5))
            except TimeoutError:
                break
            limited += op["op"] == "status" and "rate limit" in op["msg"]
        assert 100 <= limited <= 160, limited  # burst 50 (plus what refilled) got through


def test_fragments_and_cbor_and_png_round_trip(small_hub):
    with ws_connect(f"ws://127.0.0.1:{small_hub.port}", max_size=None) as ws:
        sub = {"op": "subscribe", "topic": "/xrdt/state", "fragment_size": 100}
        ws.send(json.dumps(sub))
        parts: dict[int, str] = {}

        def collect(raw) -> bool:
            op = json.loads(raw)
            if op["op"] == "fragment":
                parts[op["num"]] = op["data"]
                return len(parts) == op["total"]
            return False

        recv_until(ws, collect)
        assert len(parts) > 3
        whole = json.loads("".join(parts[i] for i in range(len(parts))))
        assert whole["op"] == "publish" and whole["topic"] == "/xrdt/state"
        ws.send(json.dumps({"op": "unsubscribe", "topic": "/xrdt/state"}))
        ws.send(json.dumps({"op": "subscribe", "topic": "/xrdt/state", "compression": "cbor"}))
        import cbor2

        raw = recv_until(ws, lambda r: isinstance(r, bytes))
        assert cbor2.loads(raw)["topic"] == "/xrdt/state"
        ws.send(json.dumps({"op": "unsubscribe", "topic": "/xrdt/state"}))
        ws.send(json.dumps({"op": "subscribe", "topic": "/xrdt/state", "compression": "png"}))
        from xrdt.twin.protocol import png_decode

        raw = recv_until(ws, lambda r: isinstance(r, str) and json.loads(r)["op"] == "png")
        inner = json.loads(png_decode(json.loads(raw)["data"], 1 << 22))
        assert inner["topic"] == "/xrdt/state"
        # and fragments in: a goal sent in three pieces arrives whole
        text = json.dumps({"op": "advertise", "topic": "/xrdt/goal",
                           "type": "geometry_msgs/msg/PoseStamped"})  # fmt: skip
        for i, k in enumerate(range(0, len(text), len(text) // 3 + 1)):
            frag = {"op": "fragment", "id": "g", "data": text[k : k + len(text) // 3 + 1],
                    "num": i, "total": 3}  # fmt: skip
            ws.send(json.dumps(frag))
        ws.send(json.dumps({"op": "publish", "topic": "/xrdt/goal",
                            "msg": {"pose": {"position": {"x": 3.0}}}}))  # fmt: skip
        ws.send(json.dumps({"op": "unsubscribe", "topic": "/xrdt/state"}))
        ws.send(json.dumps({"op": "subscribe", "topic": "/xrdt/state"}))

        def goal_seen(raw) -> bool:
            if isinstance(raw, bytes):
                return False
            op = json.loads(raw)
            assert op["op"] != "status", op
            return op["op"] == "publish" and op["msg"]["goal"] == [3.0, 0.0]

        recv_until(ws, goal_seen)


def _raw_ws(port: int) -> socket.socket:
    """A WebSocket opened by hand on a socket with a tiny receive buffer, then never read: the
    slowest subscriber there is."""
    sock = socket.socket()
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1024)
    sock.connect(("127.0.0.1", port))
    sock.sendall(
        b"GET / HTTP/1.1\r\nHost: 127.0.0.1\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
        b"Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n\r\n"
    )
    assert b"101" in sock.recv(1024)
    return sock


def _send_text(sock: socket.socket, text: str) -> None:
    """One masked client text frame (RFC 6455)."""
    import os
    import struct

    data = text.encode()
    mask = os.urandom(4)
    head = bytes([0x81])
    n = len(data)
    head += bytes([0x80 | n]) if n < 126 else bytes([0x80 | 126]) + struct.pack(">H", n)
    sock.sendall(head + mask + bytes(b ^ mask[i % 4] for i, b in enumerate(data)))


def test_a_slow_subscriber_loses_its_own_oldest_messages(hub):
    """A subscriber that stops reading fills its queues: the hub drops its oldest messages,
    while the ticks and a stock client stay at 10 Hz."""
    import numpy as np

    from xrdt.twin.messages import Image

    ros = connect(hub.port)
    slow = _raw_ws(hub.port)
    try:
        got: list[float] = []
        roslibpy.Topic(ros, "/xrdt/overlays", "xrdt_msgs/msg/OverlayArray").subscribe(
            lambda m: got.append(time.monotonic())
        )
        for t in ("/headset/9/segmentation", "/xrdt/overlays", "/xrdt/state"):
            _send_text(slow, json.dumps({"op": "subscribe", "topic": t, "queue_length": 5}))
        seg = Image.of(np.zeros((480, 640), np.uint8), 0.0).model_dump(exclude_none=True)
        t0 = time.monotonic()
        with ws_connect(f"ws://127.0.0.1:{hub.port}", max_size=None) as cam:
            while time.monotonic() - t0 < 4.0:  # 400 kB images at 10 Hz
                cam.send(json.dumps({"op": "publish", "topic": "/headset/9/segmentation",
                                     "msg": seg}))  # fmt: skip
                time.sleep(0.1)
            status = json.loads(
                urllib.request.urlopen(f"http://127.0.0.1:{hub.port}/status").read()
            )
        mine = [c for c in status["clients"] if "/headset/9/segmentation" in c["subscriptions"]]
        assert len(mine) == 1
        subs = mine[0]["subscriptions"]
        assert subs["/headset/9/segmentation"]["dropped"] > 10, subs
        assert all(s["queued"] <= 5 for s in subs.values())
        rate = len([t for t in got if t > t0 + 0.5]) / (time.monotonic() - t0 - 0.5)
        assert 8.5 <= rate <= 11.5, rate  # the stock client kept its 10 Hz
        assert status["deadline_misses"] == 0
    finally:
        slow.close()
        ros.close()
