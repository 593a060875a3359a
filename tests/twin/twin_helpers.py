"""Helpers of the twin tests: stock roslibpy clients (from PyPI) that act as robot, operator and
viewer, and bounded waits."""

from __future__ import annotations

import json
import math
import threading
import time
from typing import Any

import pytest

roslibpy = pytest.importorskip("roslibpy", reason="roslibpy (the dev extra) is not installed")


def odom_msg(x: float, y: float, yaw: float = 0.0, stamp: float | None = None) -> dict[str, Any]:
    t = time.time() if stamp is None else stamp
    return {
        "header": {"stamp": {"sec": int(t), "nanosec": int((t % 1) * 1e9)}, "frame_id": "map"},
        "child_frame_id": "base_link",
        "pose": {
            "pose": {
                "position": {"x": x, "y": y, "z": 0.0},
                "orientation": {"x": 0.0, "y": 0.0, "z": math.sin(yaw / 2), "w": math.cos(yaw / 2)},
            }
        },
    }


def goal_msg(x: float, y: float) -> dict[str, Any]:
    return {"header": {"frame_id": "map"}, "pose": {"position": {"x": x, "y": y, "z": 0.0}}}


class OdomFeeder:
    """A roslibpy 'robot' that publishes a fixed pose at 50 Hz until stopped."""

    def __init__(self, ros: Any, x: float = 0.0, y: float = 0.0, yaw: float = 0.0) -> None:
        self.topic = roslibpy.Topic(ros, "/robot/odom", "nav_msgs/msg/Odometry")
        self.topic.advertise()
        self.pose = (x, y, yaw)
        self.running = threading.Event()
        self.last_sent = 0.0
        self._thread: threading.Thread | None = None

    def start(self) -> OdomFeeder:
        self.running.set()
        self._thread = threading.Thread(target=self._loop, daemon=True)
        self._thread.start()
        return self

    def _loop(self) -> None:
        t_end = time.monotonic() + 60  # bounded
        while self.running.is_set() and time.monotonic() < t_end:
            self.topic.publish(roslibpy.Message(odom_msg(*self.pose)))
            self.last_sent = time.monotonic()
            time.sleep(0.02)

    def stop(self) -> float:
        """Stop publishing; the monotonic time of the last message sent."""
        self.running.clear()
        if self._thread is not None:
            self._thread.join()
        return self.last_sent


def connect(port: int) -> Any:
    ros = roslibpy.Ros(host="127.0.0.1", port=port)
    ros.run(timeout=10)
    assert ros.is_connected
    return ros


def wait_for(pred: Any, timeout: float = 5.0, what: str = "condition") -> None:
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if pred():
            return
        time.sleep(0.01)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


def fuzz_frames() -> Any:
    """A hypothesis strategy of text frames: random ops with random fields, valid protocol
    messages with one leaf replaced by a random JSON value, and random text."""
    from hypothesis import strategies as st

    from xrdt.twin.messages import SCHEMAS
    from xrdt.twin.protocol import OPS, TOPICS

    leaf = (
        st.none() | st.booleans() | st.integers(-(2**70), 2**70)
        | st.floats(allow_nan=True, allow_infinity=True) | st.text(max_size=12)
    )  # fmt: skip
    value = st.recursive(
        leaf,
        lambda c: st.lists(c, max_size=4) | st.dictionaries(st.text(max_size=8), c, max_size=4),
        max_leaves=12,
    )
    topics = st.sampled_from([t.replace("<id>", "3") for t, _, _ in TOPICS] + ["/x", ""])
    fields = {
        "id": st.text(max_size=8), "topic": topics | st.text(max_size=10), "msg": value,
        "type": st.sampled_from(sorted(SCHEMAS)) | st.text(max_size=10),
        "throttle_rate": st.integers(-5, 10_000), "queue_length": st.integers(-5, 50_000),
        "compression": st.sampled_from(["none", "png", "cbor", "zip"]),
        "fragment_size": st.integers(-1, 1000), "service": st.sampled_from(["/xrdt/estop", "/x"]),
        "args": value, "data": st.text(max_size=30), "num": st.integers(-2, 5),
        "total": st.integers(-2, 5),
    }  # fmt: skip
    ops = st.fixed_dictionaries(
        {"op": st.sampled_from([*OPS, "bogus", ""])},
        optional=fields,  # type: ignore[arg-type]
    )
    good = {
        "/robot/odom": odom_msg(1.0, 0.0),
        "/xrdt/goal": goal_msg(3.0, 0.0),
        "/people/tracked": {"people": [{"id": 1, "position": {"x": 4.0, "y": 0.0, "z": 0.0}}]},
    }

    def mutate(base: dict[str, Any], path: list[str], new: Any) -> dict[str, Any]:
        out = json.loads(json.dumps(base))
        node = out
        for key in path[:-1]:
            node = node.setdefault(key, {}) if isinstance(node, dict) else node
        if isinstance(node, dict) and path:
            node[path[-1]] = new
        return out

    paths = st.lists(
        st.sampled_from(["header", "stamp", "sec", "pose", "position", "x", "people", "id"]),
        min_size=1, max_size=4,
    )  # fmt: skip
    mutated = st.builds(
        lambda topic, path, new: {"op": "publish", "topic": topic,
                                  "msg": mutate(good[topic], path, new)},
        st.sampled_from(sorted(good)), paths, value,
    )  # fmt: skip
    as_text = (ops | mutated).map(lambda d: json.dumps(d, allow_nan=True))
    return as_text | st.text(max_size=60)
