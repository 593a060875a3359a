"""`xrdt robot-bridge`: a ROS 2 robot (its own rosbridge server) joined to the twin hub.

Robot side: a stock roslibpy client of the robot's rosbridge (`--rosbridge ws://ROBOT:9090`);
it subscribes the robot's odometry (default `/odometry/filtered`, `nav_msgs/msg/Odometry`, as on
a Husky with `husky_control`) and publishes velocity commands (default `/cmd_vel`,
`geometry_msgs/msg/Twist`; `geometry_msgs/msg/TwistStamped` as Jazzy's diff-drive controller
expects). Hub side: a `robot` client of the hub (`/robot/odom` out, `/robot/cmd_vel` in).

* Frames: the robot's odometry is in its `odom` frame; the hub wants `map`. The pose is mapped
  through map←odom, either a static offset (`map_from_odom`: x, y, yaw) or the latest map→odom
  transform on `/tf` (`tf2_msgs/msg/TFMessage`, as a localiser publishes it). The twist is in
  the body frame and passes unchanged. Without a map→odom transform yet, odometry is not
  forwarded (the hub then holds the robot: no odometry).
* Safety: a command older than `cmd_timeout`, or the hub's connection lost, makes the bridge
  publish one zero command to the robot, then nothing until a new command arrives (the robot's
  own controller timeout is the next layer). A lost hub connection is retried every
  `reconnect` s; roslibpy reconnects to the robot's rosbridge by itself and re-subscribes, and
  commands while the robot is unreachable are dropped, not queued for later.
"""

from __future__ import annotations

import contextlib
import logging
import math
import threading
import time
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field

from xrdt.twin.clients.connection import Connection

log = logging.getLogger("xrdt.bridge")

CmdType = Literal["geometry_msgs/msg/Twist", "geometry_msgs/msg/TwistStamped"]


class BridgeConfig(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    rosbridge: str = Field(description="the robot's rosbridge server, ws://HOST:PORT")
    hub: str = Field("ws://127.0.0.1:9090", description="the twin hub, ws:// or wss://")
    token: str | None = Field(None, description="the hub token (role robot)")
    cafile: str | None = Field(None, description="certificate to trust for a wss:// hub")
    odom_topic: str = "/odometry/filtered"
    odom_type: str = "nav_msgs/msg/Odometry"
    cmd_topic: str = "/cmd_vel"
    cmd_type: CmdType = "geometry_msgs/msg/Twist"
    cmd_frame: str = Field("base_link", description="frame_id of TwistStamped commands")
    frames: Literal["static", "tf"] = Field(
        "static", description="map←odom from map_from_odom, or from /tf"
    )
    map_from_odom: tuple[float, float, float] = Field(
        (0.0, 0.0, 0.0), description="static map←odom: x (m), y (m), yaw (rad)"
    )
    tf_topic: str = "/tf"
    map_frame: str = "map"
    odom_frame: str = "odom"
    cmd_timeout: float = Field(0.5, gt=0, description="a hub command older than this stops, s")
    reconnect: float = Field(1.0, gt=0, description="s between tries to reach the hub")


def _check_url(url: str, what: str) -> str:
    if not url.startswith(("ws://", "wss://")):
        raise ValueError(f"--{what} must start with ws:// or wss://, got {url!r}")
    return url


def compose(offset: tuple[float, float, float], x: float, y: float, yaw: float) -> tuple:
    """map pose of an odom-frame pose (x, y, yaw) through map←odom = offset (x, y, yaw)."""
    ox, oy, oyaw = offset
    c, s = math.cos(oyaw), math.sin(oyaw)
    yaw_m = math.atan2(math.sin(oyaw + yaw), math.cos(oyaw + yaw))
    return ox + c * x - s * y, oy + s * x + c * y, yaw_m


def _yaw(q: dict[str, Any]) -> float:
    x, y, z, w = (float(q.get(k, 0.0)) for k in ("x", "y", "z", "w"))
    n = math.sqrt(x * x + y * y + z * z + w * w)
    if not n > 1e-9:
        raise ValueError("orientation quaternion has zero norm")
    x, y, z, w = x / n, y / n, z / n, w / n
    return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def odom_to_map(msg: dict[str, Any], offset: tuple[float, float, float]) -> dict[str, Any]:
    """The robot's Odometry (odom frame) as the hub's `/robot/odom` (map frame)."""
    p = msg["pose"]["pose"]
    x, y, yaw = compose(
        offset, float(p["position"]["x"]), float(p["position"]["y"]), _yaw(p["orientation"])
    )
    if not all(math.isfinite(v) for v in (x, y, yaw)):
        raise ValueError("odometry pose is not finite")
    tw = msg.get("twist", {}).get("twist", {})
    return {
        "header": {"stamp": msg["header"]["stamp"], "frame_id": "map"},
        "child_frame_id": msg.get("child_frame_id") or "base_link",
        "pose": {
            "pose": {
                "position": {"x": x, "y": y, "z": float(p["position"].get("z", 0.0))},
                "orientation": {"x": 0.0, "y": 0.0, "z": math.sin(yaw / 2), "w": math.cos(yaw / 2)},
            }
        },
        "twist": {
            "twist": {
                "linear": {k: float(tw.get("linear", {}).get(k, 0.0)) for k in "xyz"},
                "angular": {k: float(tw.get("angular", {}).get(k, 0.0)) for k in "xyz"},
            }
        },
    }


def map_from_tf(msg: dict[str, Any], map_frame: str, odom_frame: str) -> tuple | None:
    """map←odom (x, y, yaw) from a TFMessage when it holds that transform, else None."""
    for t in msg.get("transforms", []):
        parent = t.get("header", {}).get("frame_id", "").lstrip("/")
        if parent == map_frame and t.get("child_frame_id", "").lstrip("/") == odom_frame:
            tr = t["transform"]
            return (
                float(tr["translation"]["x"]),
                float(tr["translation"]["y"]),
                _yaw(tr["rotation"]),
            )
    return None


def command(cfg: BridgeConfig, v: float, w: float, now: float) -> dict[str, Any]:
    twist = {"linear": {"x": v, "y": 0.0, "z": 0.0}, "angular": {"x": 0.0, "y": 0.0, "z": w}}
    if cfg.cmd_type == "geometry_msgs/msg/Twist":
        return twist
    stamp = {"sec": int(now), "nanosec": int((now % 1.0) * 1e9)}
    return {"header": {"stamp": stamp, "frame_id": cfg.cmd_frame}, "twist": twist}


class RobotBridge:
    """`bridge.run(duration)`; `stats` counts what crossed (for logs and tests)."""

    def __init__(self, cfg: BridgeConfig) -> None:
        _check_url(cfg.rosbridge, "rosbridge")
        _check_url(cfg.hub, "hub")
        self.cfg = cfg
        self.offset: tuple[float, float, float] | None = (
            cfg.map_from_odom if cfg.frames == "static" else None
        )
        self.hub: Connection | None = None
        self.lock = threading.Lock()
        self.last_cmd_t = -math.inf
        self.moving = False  # the last command sent to the robot was nonzero
        self.stats = {"odom_in": 0, "odom_out": 0, "cmd_in": 0, "cmd_out": 0, "stops": 0,
                      "cmd_dropped": 0, "hub_connects": 0, "bad": 0}  # fmt: skip
        self._stop = threading.Event()
        self._next_try = 0.0

    # ---- robot side ----------------------------------------------------------------------
    def _open_robot(self) -> Any:
        import roslibpy

        url = self.cfg.rosbridge
        self.ros = roslibpy.Ros(host=url)
        self.ros.run(timeout=30)
        self.cmd_pub = roslibpy.Topic(self.ros, self.cfg.cmd_topic, self.cfg.cmd_type)
        self.cmd_pub.advertise()
        self.odom_sub = roslibpy.Topic(self.ros, self.cfg.odom_topic, self.cfg.odom_type)
        self.odom_sub.subscribe(self._on_odom)
        if self.cfg.frames == "tf":
            self.tf_sub = roslibpy.Topic(self.ros, self.cfg.tf_topic, "tf2_msgs/msg/TFMessage")
            self.tf_sub.subscribe(self._on_tf)
        return self.ros

    def _on_tf(self, msg: dict[str, Any]) -> None:
        try:
            off = map_from_tf(msg, self.cfg.map_frame, self.cfg.odom_frame)
        except (KeyError, TypeError, ValueError):
            self.stats["bad"] += 1
            return
        if off is not None:
            self.offset = off

    def _on_odom(self, msg: dict[str, Any]) -> None:
        self.stats["odom_in"] += 1
        offset, hub = self.offset, self.hub
        if offset is None or hub is None or hub.closed.is_set():
            return
        try:
            out = odom_to_map(msg, offset)
        except (KeyError, TypeError, ValueError) as exc:
            self.stats["bad"] += 1
            log.warning("robot odometry dropped: %s", exc)
            return
        try:
            hub.publish("/robot/odom", out)
            self.stats["odom_out"] += 1
        except Exception:  # the hub went away mid-send: the reconnect loop handles it
            pass

    def _send(self, v: float, w: float) -> None:
        import roslibpy

        if not self.ros.is_connected:
            # roslibpy would queue it and send it on reconnection, late: drop it instead (the
            # robot's own command timeout holds it meanwhile).
            self.stats["cmd_dropped"] += 1
            return
        self.cmd_pub.publish(roslibpy.Message(command(self.cfg, v, w, time.time())))
        self.stats["cmd_out"] += 1

    # ---- hub side ------------------------------------------------------------------------
    def _on_cmd(self, msg: dict[str, Any]) -> None:
        try:
            v, w = float(msg["linear"]["x"]), float(msg["angular"]["z"])
        except (KeyError, TypeError, ValueError):
            self.stats["bad"] += 1
            return
        if not (math.isfinite(v) and math.isfinite(w)):
            v = w = 0.0
        self.stats["cmd_in"] += 1
        with self.lock:
            self.last_cmd_t = time.monotonic()
            self.moving = v != 0.0 or w != 0.0
            self._send(v, w)

    def _connect_hub(self) -> Connection | None:
        try:
            conn = Connection(self.cfg.hub, token=self.cfg.token, cafile=self.cfg.cafile)
        except ValueError as exc:
            log.warning("%s; retrying in %g s", exc, self.cfg.reconnect)
            return None
        conn.advertise("/robot/odom", "nav_msgs/msg/Odometry")
        conn.subscribe("/robot/cmd_vel", self._on_cmd, queue_length=1)
        self.stats["hub_connects"] += 1
        log.info("connected to the hub at %s", self.cfg.hub)
        return conn

    def _stop_once(self, why: str) -> None:
        with self.lock:
            if self.moving:
                self._send(0.0, 0.0)
                self.moving = False
                self.stats["stops"] += 1
                log.warning("robot stopped: %s", why)

    def watch(self, now: float) -> None:
        """One check (50 Hz): reconnect a lost hub, stop the robot once on loss or stale data."""
        hub = self.hub
        if hub is None or hub.closed.is_set():
            if hub is not None:
                self.hub = None
                self._stop_once("hub connection lost")
                with_close(hub)
            if now >= self._next_try:
                self.hub = self._connect_hub()
                self._next_try = now + self.cfg.reconnect
        elif now - self.last_cmd_t > self.cfg.cmd_timeout:
            self._stop_once(f"no hub command for {self.cfg.cmd_timeout:g} s")

    def run(self, duration: float | None = None) -> None:
        """Bridge until `duration` s have passed (None: until interrupted or `stop()`)."""
        self._open_robot()
        t_end = math.inf if duration is None else time.monotonic() + duration
        try:
            while not self._stop.is_set() and time.monotonic() < t_end:
                self.watch(time.monotonic())
                self._stop.wait(0.02)
        finally:
            self._stop_once("bridge stopping")
            if self.hub is not None:
                with_close(self.hub)
            time.sleep(0.1)  # let the zero leave
            self.ros.close()

    def stop(self) -> None:
        self._stop.set()


def with_close(conn: Connection) -> None:
    with contextlib.suppress(Exception):
        conn.close()


def run_bridge(cfg: BridgeConfig, duration: float | None = None) -> dict[str, int]:
    bridge = RobotBridge(cfg)
    with contextlib.suppress(KeyboardInterrupt):
        bridge.run(duration)
    return dict(bridge.stats)
