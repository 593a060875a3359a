"""The robot bridge's own logic, without a network: frames (odom → map, static or from /tf),
the command types, and the stop-once rule on stale or lost hub commands."""

from __future__ import annotations

import math
import threading

import numpy as np
import pytest

from xrdt.twin.bridges.ros2 import (
    BridgeConfig,
    RobotBridge,
    command,
    compose,
    map_from_tf,
    odom_to_map,
)
from xrdt.twin.messages import Odometry


def _odom(x: float, y: float, yaw: float, v: float = 0.4, w: float = 0.1) -> dict:
    q = {"x": 0, "y": 0, "z": math.sin(yaw / 2), "w": math.cos(yaw / 2)}
    return {
        "header": {"stamp": {"sec": 5, "nanosec": 10}, "frame_id": "odom"},
        "child_frame_id": "base_link",
        "pose": {"pose": {"position": {"x": x, "y": y, "z": 0.0}, "orientation": q}},
        "twist": {"twist": {"linear": {"x": v}, "angular": {"z": w}}},
    }


def test_odom_to_map_is_the_rigid_transform_and_keeps_the_body_twist():
    rng = np.random.default_rng(0)
    for _ in range(200):
        off = (rng.uniform(-5, 5), rng.uniform(-5, 5), rng.uniform(-math.pi, math.pi))
        x, y, yaw = rng.uniform(-5, 5), rng.uniform(-5, 5), rng.uniform(-math.pi, math.pi)
        out = odom_to_map(_odom(x, y, yaw), off)
        msg = Odometry.model_validate(out)  # the hub's schema accepts it
        c, s = math.cos(off[2]), math.sin(off[2])
        T = np.array([[c, -s, off[0]], [s, c, off[1]], [0, 0, 1]])
        want = T @ np.array([x, y, 1.0])
        assert msg.pose.pose.position.x == pytest.approx(want[0])
        assert msg.pose.pose.position.y == pytest.approx(want[1])
        d = msg.pose.pose.orientation.yaw() - (yaw + off[2])
        assert math.atan2(math.sin(d), math.cos(d)) == pytest.approx(0.0, abs=1e-9)
        assert msg.header.frame_id == "map" and msg.header.stamp.sec == 5
        assert msg.twist.twist.linear.x == 0.4 and msg.twist.twist.angular.z == 0.1
    assert compose((1.0, 2.0, math.pi / 2), 1.0, 0.0, 0.0) == pytest.approx((1.0, 3.0, math.pi / 2))


def test_map_from_tf_picks_map_to_odom_and_ignores_other_transforms():
    tf = {"transforms": [
        {"header": {"frame_id": "odom"}, "child_frame_id": "base_link",
         "transform": {"translation": {"x": 9, "y": 9, "z": 0}, "rotation": {"w": 1}}},
        {"header": {"frame_id": "/map"}, "child_frame_id": "odom",
         "transform": {"translation": {"x": 1.5, "y": -2.0, "z": 0},
                       "rotation": {"x": 0, "y": 0, "z": math.sin(0.3), "w": math.cos(0.3)}}},
    ]}  # fmt: skip
    assert map_from_tf(tf, "map", "odom") == pytest.approx((1.5, -2.0, 0.6))
    assert map_from_tf({"transforms": tf["transforms"][:1]}, "map", "odom") is None


def test_command_layouts():
    tw = BridgeConfig(rosbridge="ws://127.0.0.1:1")
    st = BridgeConfig(rosbridge="ws://127.0.0.1:1", cmd_type="geometry_msgs/msg/TwistStamped")
    assert command(tw, 0.5, -0.2, 10.25) == {
        "linear": {"x": 0.5, "y": 0.0, "z": 0.0}, "angular": {"x": 0.0, "y": 0.0, "z": -0.2}
    }  # fmt: skip
    s = command(st, 0.5, -0.2, 10.25)
    assert s["header"] == {"stamp": {"sec": 10, "nanosec": 250000000}, "frame_id": "base_link"}
    assert s["twist"] == command(tw, 0.5, -0.2, 10.25)
    with pytest.raises(ValueError, match="--rosbridge must start with ws://"):
        RobotBridge(BridgeConfig(rosbridge="http://robot:9090"))


class _Hub:
    def __init__(self) -> None:
        self.closed = threading.Event()

    def close(self) -> None:
        pass


def test_stale_or_lost_commands_stop_the_robot_once_then_nothing(monkeypatch):
    b = RobotBridge(BridgeConfig(rosbridge="ws://127.0.0.1:1", cmd_timeout=0.5, reconnect=100))
    sent: list[tuple[float, float]] = []
    monkeypatch.setattr(b, "_send", lambda v, w: sent.append((v, w)))
    monkeypatch.setattr(b, "_connect_hub", lambda: None)
    b.hub = _Hub()  # type: ignore[assignment]
    b._on_cmd({"linear": {"x": 0.6}, "angular": {"z": 0.2}})
    t = b.last_cmd_t
    b.watch(t + 0.4)
    assert sent == [(0.6, 0.2)]
    b.watch(t + 0.6)
    b.watch(t + 0.7)
    assert sent == [(0.6, 0.2), (0.0, 0.0)] and b.stats["stops"] == 1
    # A new command drives again; then the hub connection drops: one zero, then nothing.
    b._on_cmd({"linear": {"x": 0.3}, "angular": {"z": 0.0}})
    b.hub.closed.set()
    b.watch(b.last_cmd_t + 0.01)
    b.watch(b.last_cmd_t + 0.02)
    assert sent[-2:] == [(0.3, 0.0), (0.0, 0.0)] and b.stats["stops"] == 2
    # NaN from the hub is a stop, not a command.
    b.hub = _Hub()  # type: ignore[assignment]
    b._on_cmd({"linear": {"x": float("nan")}, "angular": {"z": 0.0}})
    assert sent[-1] == (0.0, 0.0) and not b.moving


def test_commands_while_the_robot_is_unreachable_are_dropped_not_queued():
    b = RobotBridge(BridgeConfig(rosbridge="ws://127.0.0.1:1"))
    published: list = []
    b.cmd_pub = type("Pub", (), {"publish": lambda self, m: published.append(m)})()
    b.ros = type("Ros", (), {"is_connected": False})()
    b._send(0.5, 0.0)
    assert published == [] and b.stats["cmd_dropped"] == 1
    b.ros.is_connected = True
    b._send(0.5, 0.0)
    assert len(published) == 1 and b.stats["cmd_out"] == 1


def test_bad_robot_odometry_is_dropped_and_counted():
    b = RobotBridge(BridgeConfig(rosbridge="ws://127.0.0.1:1"))
    sent: list = []
    b.hub = type(
        "Hub", (), {"closed": threading.Event(), "publish": lambda s, t, m: sent.append(m)}
    )()
    bad_nan = _odom(float("nan"), 0.0, 0.0)
    bad_quat = _odom(1.0, 0.0, 0.0)
    bad_quat["pose"]["pose"]["orientation"] = {"x": 0, "y": 0, "z": 0, "w": 0}
    for msg in (bad_nan, bad_quat, {"header": {}}, {"pose": "x"}):
        b._on_odom(msg)
    assert sent == [] and b.stats["bad"] == 4 and b.stats["odom_in"] == 4
    b._on_odom(_odom(1.0, 2.0, 0.0))
    assert len(sent) == 1 and b.stats["odom_out"] == 1
    # /tf mode: nothing is forwarded until a map→odom transform has arrived.
    t = RobotBridge(BridgeConfig(rosbridge="ws://127.0.0.1:1", frames="tf"))
    t.hub = b.hub
    t._on_odom(_odom(1.0, 2.0, 0.0))
    t._on_tf({"transforms": [{"header": {"frame_id": "map"}, "child_frame_id": "odom",
                              "transform": {"translation": {"x": 1, "y": 0, "z": 0},
                                            "rotation": {"w": 1}}}]})  # fmt: skip
    t._on_odom(_odom(1.0, 2.0, 0.0))
    assert len(sent) == 2 and sent[-1]["pose"]["pose"]["position"]["x"] == 2.0
