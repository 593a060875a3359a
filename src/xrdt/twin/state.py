"""The twin's state: per-client buffers of what arrived, synchronised onto the hub's tick times.

Every input is kept with the hub's receive stamp and the sender's stamp. Each client's clock
offset (sender clock + offset ≈ hub clock) is the median of receive − send over its last 64
messages (`data.sync.estimate_clock_offset`); a message without a sender stamp (0) is placed at
its receive time. At a tick (`snapshot(t)`) every stream is sampled at t: a person's position is
interpolated between the samples around t (`data.sync.interpolate_pose`, which marks a gap over
0.25 s invalid; the newest sample stands in then), or extrapolated linearly from the last two for at
most `max_extrapolation` s (headsets stream at 10 Hz, so the newest sample is usually less than
one period old); the robot's pose is carried forward from its newest odometry by the unicycle
with the reported (v, ω), over its age. The same code runs live and in `xrdt replay`.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from xrdt.data.sync import estimate_clock_offset, interpolate_pose
from xrdt.twin import messages as m
from xrdt.twin.environment import Environment
from xrdt.types import EgoObservation

BUFFER = 64  # samples kept per stream (6.4 s at 10 Hz)
ARRIVALS = 20  # headset pose receive times kept for the tick phase (twin/phase.py)


@dataclass
class ClockModel:
    """One client's clock offset from the pairs (send, receive) of its messages."""

    pairs: deque[tuple[float, float]] = field(default_factory=lambda: deque(maxlen=BUFFER))
    offset: float = 0.0

    def add(self, send: float, receive: float) -> float:
        """Hub time of a message sent at `send` (sender clock) and received at `receive`."""
        if send <= 0.0:
            return receive
        self.pairs.append((send, receive))
        s, r = zip(*self.pairs, strict=True)
        self.offset = estimate_clock_offset(np.array(s), np.array(r))
        # A message never counts as newer than its arrival.
        return min(send + self.offset, receive)


@dataclass
class PersonStream:
    """Where one person was seen: times (hub clock, s) and positions (m), newest last."""

    source: str  # "headset/<id>" or "tracked"
    times: deque[float] = field(default_factory=lambda: deque(maxlen=BUFFER))
    xy: deque[tuple[float, float]] = field(default_factory=lambda: deque(maxlen=BUFFER))
    yaw: deque[float] = field(default_factory=lambda: deque(maxlen=BUFFER))
    sent: float = 0.0  # sender's stamp of the newest sample (its own clock), s

    def add(self, t: float, x: float, y: float, yaw: float = 0.0, sent: float = 0.0) -> None:
        if self.times and t < self.times[-1]:
            return  # out of order: older than what we have
        self.sent = sent
        self.times.append(t)
        self.xy.append((x, y))
        self.yaw.append(yaw)

    def at(self, t: float, max_extrapolation: float) -> tuple[np.ndarray, float]:
        """Position (2,) at t and the age of the newest sample at t (s)."""
        ts = np.fromiter(self.times, float)
        p = np.array(self.xy, dtype=np.float64)
        age = t - ts[-1]
        if len(ts) == 1:
            return p[-1].copy(), age
        if ts[0] <= t <= ts[-1]:
            # The data pipeline's interpolation: nothing is invented across a dropout.
            pos, _, ok = interpolate_pose(ts, p, np.zeros((len(ts), 1)), np.array([t]), 0.25)
            return (pos[0] if ok[0] else p[-1].copy()), age
        span = ts[-1] - ts[-2]
        if span <= 0 or t < ts[0]:
            return p[-1].copy(), age
        tau = min(max(t - ts[-1], 0.0), max_extrapolation)
        return p[-1] + (p[-1] - p[-2]) / span * tau, age


@dataclass
class HeadsetFrame:
    """The newest of each of a headset's streams (for predictors that read headsets)."""

    gaze: tuple[float, float] | None = None
    keypoints: np.ndarray | None = None  # (M, 17, 2) px
    segmentation: np.ndarray | None = None  # (H, W) uint8
    camera: m.CameraInfo | None = None


@dataclass
class Snapshot:
    """The twin at one tick: everything the tick code reads (hub clock, SI units)."""

    tick: int
    t: float
    robot: np.ndarray | None  # (5,) x, y, yaw, v, ω at t
    robot_age: float  # s since the newest odometry (inf: none)
    people: dict[int, np.ndarray]  # track id -> (2,) position at t
    ages: dict[int, float]  # track id -> age of the newest observation, s
    sources: dict[int, str]
    sent: dict[int, float]  # track id -> sender's stamp of the newest observation, s
    ego: dict[int, EgoObservation]
    goal: np.ndarray | None  # (2,) or (3,)
    estop: bool
    operator_lost: bool
    obstacles: tuple[
        np.ndarray, ...
    ] = ()  # sensed obstacle polygons (V, 2), map (twin/environment)
    env_version: int = 0  # changes when `obstacles` do
    strategy: str | None = None  # the strategy the planner follows (twin/strategies.py)


class TwinState:
    """Everything the hub has heard, ingested in arrival order (`ingest`, `client_left`)."""

    def __init__(self, max_extrapolation: float = 0.2, forget_after: float = 5.0) -> None:
        self.max_extrapolation = max_extrapolation
        self.forget_after = forget_after
        self.clocks: dict[str, ClockModel] = {}
        self.odom: deque[tuple[float, float, float, float, float, float]] = deque(maxlen=BUFFER)
        self.people: dict[str, PersonStream] = {}  # key "headset/<id>" or "tracked/<id>"
        self.ids: dict[str, int] = {}  # stream key -> track id (first come, first numbered)
        self.headsets: dict[str, HeadsetFrame] = {}
        self.arrivals: dict[str, deque[float]] = {}  # headset id -> pose receive times (hub s)
        self.env = Environment()
        self.goal: np.ndarray | None = None
        self.goal_client: str | None = None
        self.strategy: str | None = None
        self.estop = False
        self.operator_lost = False
        self.tick = 0

    def _hub_time(self, client: str, header: m.Header, receive: float) -> float:
        return self.clocks.setdefault(client, ClockModel()).add(header.stamp.to_sec(), receive)

    def _person(self, key: str, source: str) -> PersonStream:
        if key not in self.people:
            self.people[key] = PersonStream(source)
            self.ids.setdefault(key, len(self.ids))
        return self.people[key]

    def ingest(self, topic: str, client: str, msg: Any, receive: float) -> None:
        """Take one validated message (`twin.messages` model) received at `receive` (hub s)."""
        if topic == "/robot/odom":
            t = self._hub_time(client, msg.header, receive)
            p, tw = msg.pose.pose, msg.twist.twist
            if not self.odom or t >= self.odom[-1][0]:
                self.odom.append(
                    (t, p.position.x, p.position.y, p.orientation.yaw(), tw.linear.x, tw.angular.z)
                )
        elif topic == "/map":
            self.env.grid(msg)
        elif topic == "/scan":
            pose = np.array(self.odom[-1][1:4]) if self.odom else None
            self.env.scan(msg, pose)
        elif topic == "/people/tracked":
            t = self._hub_time(client, msg.header, receive)
            for person in msg.people:
                key = f"tracked/{person.id}"
                self._person(key, "tracked").add(
                    t, person.position.x, person.position.y, sent=msg.header.stamp.to_sec()
                )
        elif topic == "/xrdt/goal":
            pos, q = msg.pose.position, msg.pose.orientation
            yaw_given = abs(q.w) < 1.0 - 1e-9 or q.z != 0.0
            self.goal = np.array([pos.x, pos.y, q.yaw()] if yaw_given else [pos.x, pos.y])
            self.goal_client = client
            self.operator_lost = False
        elif topic == "/xrdt/strategy":  # the hub has checked the name
            self.strategy = msg.name
        elif topic.startswith("/headset/"):
            hid = topic.split("/")[2]
            kind = topic.split("/")[3]
            frame = self.headsets.setdefault(hid, HeadsetFrame())
            if kind == "pose":
                t = self._hub_time(client, msg.header, receive)
                p = msg.pose.position
                self._person(f"headset/{hid}", f"headset/{hid}").add(
                    t, p.x, p.y, msg.pose.orientation.yaw(), sent=msg.header.stamp.to_sec()
                )
                self.arrivals.setdefault(hid, deque(maxlen=ARRIVALS)).append(receive)
            elif kind == "gaze":
                ok = msg.valid and msg.u is not None and msg.v is not None
                frame.gaze = (float(msg.u), float(msg.v)) if ok else None
            elif kind == "keypoints":
                kp = [[(k.x, k.y) for k in person.keypoints] for person in msg.people]
                frame.keypoints = np.array(kp, dtype=np.float64).reshape(-1, 17, 2)
            elif kind == "segmentation":
                frame.segmentation = msg.pixels()
            elif kind == "camera_info":
                frame.camera = msg

    def set_estop(self, on: bool) -> None:
        self.estop = on

    def client_left(self, client: str) -> None:
        """A client disconnected; if it set the goal, the operator is lost (the robot holds
        until a connected client sends a goal)."""
        self.clocks.pop(client, None)
        if self.goal is not None and client == self.goal_client:
            self.operator_lost = True

    def snapshot(self, t: float, commit: bool = True) -> Snapshot:
        """The twin at hub time t. commit=True (a tick's start) numbers the tick and drops the
        people unseen for `forget_after`; commit=False (the watchdog's look between ticks)
        changes nothing, so replaying the ticks alone rebuilds the same state."""
        robot, robot_age = None, math.inf
        if self.odom:
            to, x, y, yaw, v, w = self.odom[-1]
            robot_age = t - to
            tau = min(max(robot_age, 0.0), self.max_extrapolation)
            if abs(w) > 1e-9:
                x += v / w * (math.sin(yaw + w * tau) - math.sin(yaw))
                y -= v / w * (math.cos(yaw + w * tau) - math.cos(yaw))
            else:
                x += v * tau * math.cos(yaw)
                y += v * tau * math.sin(yaw)
            yaw = math.atan2(math.sin(yaw + w * tau), math.cos(yaw + w * tau))
            robot = np.array([x, y, yaw, v, w])
        people: dict[int, np.ndarray] = {}
        ages: dict[int, float] = {}
        sources: dict[int, str] = {}
        sent: dict[int, float] = {}
        ego: dict[int, EgoObservation] = {}
        for key in list(self.people):
            stream = self.people[key]
            if t - stream.times[-1] > self.forget_after:
                if commit:
                    del self.people[key]  # gone: its track id is not reused
                continue
            tid = self.ids[key]
            people[tid], ages[tid] = stream.at(t, self.max_extrapolation)
            sources[tid] = stream.source
            sent[tid] = stream.sent
            if key.startswith("headset/"):
                f = self.headsets.get(key.split("/", 1)[1], HeadsetFrame())
                ego[tid] = EgoObservation(
                    pose=np.array([*people[tid], stream.yaw[-1]]),
                    gaze=None if f.gaze is None else np.array(f.gaze),
                    keypoints=f.keypoints,
                    segmentation=f.segmentation,
                    robot=None if robot is None else robot[:3].copy(),
                )
        snap = Snapshot(
            tick=self.tick,
            t=t,
            robot=robot,
            robot_age=robot_age,
            people=people,
            ages=ages,
            sources=sources,
            sent=sent,
            ego=ego,
            goal=None if self.goal is None else self.goal.copy(),
            estop=self.estop,
            operator_lost=self.operator_lost,
            obstacles=self.env.polygons,
            env_version=self.env.version,
            strategy=self.strategy,
        )
        if commit:
            self.tick += 1
        return snap
