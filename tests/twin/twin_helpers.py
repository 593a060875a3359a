"""Helpers of the twin tests: stock roslibpy clients (from PyPI) that act as robot, operator and
viewer, and bounded waits."""

from __future__ import annotations

import contextlib
import json
import math
import threading
import time
from collections.abc import Iterator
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


def drive(
    ros: Any,
    goal: tuple[float, float] = (12.0, 0.0),
    start: tuple[float, float] = (5.0, 0.0),
    timeout: float = 5.0,
) -> tuple[OdomFeeder, list]:
    """A robot at `start` publishing odometry, a goal sent, and the robot seen being driven
    (within `timeout` s): the feeder and the list of (monotonic time, commanded v) the hub
    sends."""
    feeder = OdomFeeder(ros, *start).start()
    cmds: list[tuple[float, float]] = []
    roslibpy.Topic(ros, "/robot/cmd_vel", "geometry_msgs/msg/Twist").subscribe(
        lambda m: cmds.append((time.monotonic(), m["linear"]["x"]))
    )
    topic = roslibpy.Topic(ros, "/xrdt/goal", "geometry_msgs/msg/PoseStamped")
    topic.advertise()
    time.sleep(0.3)
    topic.publish(roslibpy.Message(goal_msg(*goal)))
    wait_for(lambda: cmds and cmds[-1][1] > 0.2, timeout, "the robot to be driven")
    return feeder, cmds


def recv_until(ws: Any, pred: Any, timeout: float = 5.0) -> Any:
    """The first frame of a raw websocket for which pred(frame) is true (bounded in time)."""
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        raw = ws.recv(timeout=max(0.01, t_end - time.monotonic()))
        if pred(raw):
            return raw
    raise AssertionError("no such frame in time")


class Walkers:
    """Two people on /people/tracked walking towards a robot at the corridor's start (from
    x = 9 and 11 m at 1.2 and 1.1 m/s), 10 Hz, until stopped or `limit` s (bounded)."""

    def __init__(self, ros: Any, limit: float = 30.0) -> None:
        self.topic = roslibpy.Topic(ros, "/people/tracked", "xrdt_msgs/msg/TrackedPersonArray")
        self.topic.advertise()
        self.limit, self.stop = limit, threading.Event()
        self._thread = threading.Thread(target=self._loop, daemon=True)

    def _loop(self) -> None:
        t0 = time.time()
        while not self.stop.is_set() and time.time() - t0 < self.limit:
            dt = time.time() - t0
            people = [
                {"id": 1, "position": {"x": 9.0 - 1.2 * dt, "y": 0.5, "z": 0.0}},
                {"id": 2, "position": {"x": 11.0 - 1.1 * dt, "y": -0.4, "z": 0.0}},
            ]
            self.topic.publish(roslibpy.Message({"people": people}))
            time.sleep(0.1)

    def __enter__(self) -> Walkers:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop.set()
        self._thread.join()


@contextlib.contextmanager
def ws_connect(url: str, **kw: Any) -> Iterator[Any]:
    """A raw WebSocket to the hub (`clients/blocking.py`: websockets' asyncio client behind a
    blocking facade, safe over wss://) that asks for `status` ops (rosbridge v2's `set_level`),
    as a client that wants to know why an op failed does."""
    from xrdt.twin.clients.blocking import connect as _connect

    with _connect(url, **kw) as ws:
        with contextlib.suppress(Exception):  # a connection the hub closes at once
            ws.send(json.dumps({"op": "set_level", "level": "error"}))
        yield ws
