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

A person unseen for `person_max_age` is *lost* (twin/lost.py): no longer in `Snapshot.people`
but in `Snapshot.lost`, with the region they could be in, until that region is observed empty
or an operator clears them (`clear_lost`). A lost person seen again is tracked again.

`ingest` is all or nothing: it computes what a message changes before it changes anything, so
a message that fails leaves no trace (an empty stream once made every later snapshot raise).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from xrdt.data.sync import estimate_clock_offset, interpolate_pose
from xrdt.geometry import World
from xrdt.twin import messages as m
from xrdt.twin.environment import Environment
from xrdt.twin.lost import LostConfig, LostRegion, LostView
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
    samples: int | None = None  # the planner's samples this tick (twin/anytime.py; None: K)
    lost: dict[int, LostView] = field(default_factory=dict)  # track id -> lost person


class TwinState:
    """Everything the hub has heard, ingested in arrival order (`ingest`, `client_left`).

    people_cap: people kept at most (seen and lost together); per_source_cap: at most per
    client (a tracker's ids, a headset's one). A message that would pass either is refused
    whole (`ValueError`), so one client cannot grow the twin without bound."""

    def __init__(
        self,
        max_extrapolation: float = 0.2,
        person_max_age: float = 0.5,
        lost: LostConfig | None = None,
        world: World | None = None,
        people_cap: int = 256,
        per_source_cap: int = 64,
    ) -> None:
        self.max_extrapolation = max_extrapolation
        self.person_max_age = person_max_age
        self.lost_cfg = lost or LostConfig()
        self.world = world or World()
        self.people_cap, self.per_source_cap = people_cap, per_source_cap
        self.clocks: dict[str, ClockModel] = {}
        self.odom: deque[tuple[float, float, float, float, float, float]] = deque(maxlen=BUFFER)
        self.people: dict[str, PersonStream] = {}  # key "headset/<id>" or "tracked/<id>"
        self.ids: dict[str, int] = {}  # stream key -> track id (first come, first numbered)
        self._next_id = 0
        self.owner: dict[str, str] = {}  # stream key -> client that last fed it
        self.regions: dict[str, LostRegion] = {}  # stream key -> where a lost person could be
        self.lost_log: list[tuple[float, int, str]] = []  # (t, track id, why) of people gone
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

    def _person(self, key: str, source: str, client: str) -> PersonStream:
        if key not in self.people:
            self.people[key] = PersonStream(source)
            if key not in self.ids:  # a lost person seen again keeps their id
                self.ids[key] = self._next_id
                self._next_id += 1
        self.owner[key] = client
        self.regions.pop(key, None)  # seen again: no longer lost
        return self.people[key]

    def _room_for(self, client: str, keys: list[str]) -> None:
        """ValueError if adding the streams `keys` (from `client`) would pass a cap."""
        new = [k for k in dict.fromkeys(keys) if k not in self.people]
        if not new:
            return
        if len(self.people) + len(new) > self.people_cap:
            raise ValueError(
                f"the twin keeps at most {self.people_cap} people ({len(self.people)} now, "
                f"{len(new)} new in this message); message refused"
            )
        mine = sum(1 for k, c in self.owner.items() if c == client and k in self.people)
        if mine + len(new) > self.per_source_cap:
            raise ValueError(
                f"one client may feed at most {self.per_source_cap} people ({mine} now, "
                f"{len(new)} new in this message); message refused"
            )

    def ingest(self, topic: str, client: str, msg: Any, receive: float) -> None:
        """Take one validated message (`twin.messages` model) received at `receive` (hub s).
        ValueError (and nothing changed) for a message the twin cannot use."""
        if topic == "/robot/odom":
            p, tw = msg.pose.pose, msg.twist.twist
            sample = (p.position.x, p.position.y, p.orientation.yaw(), tw.linear.x, tw.angular.z)
            t = self._hub_time(client, msg.header, receive)
            if not self.odom or t >= self.odom[-1][0]:
                self.odom.append((t, *sample))
        elif topic == "/map":
            self.env.grid(msg)
        elif topic == "/scan":
            pose = np.array(self.odom[-1][1:4]) if self.odom else None
            self.env.scan(msg, pose)
            if pose is not None and self.regions:
                self._carve_scan(msg, pose)
        elif topic == "/people/tracked":
            keys = [f"tracked/{person.id}" for person in msg.people]
            self._room_for(client, keys)
            t = self._hub_time(client, msg.header, receive)
            for key, person in zip(keys, msg.people, strict=True):
                self._person(key, "tracked", client).add(
                    t, person.position.x, person.position.y, sent=msg.header.stamp.to_sec()
                )
            if msg.coverage and self.regions:
                area = np.array([[v.x, v.y] for v in msg.coverage])
                seen = np.array([[q.position.x, q.position.y] for q in msg.people]).reshape(-1, 2)
                for region in self.regions.values():
                    region.carve_area(area, seen, self.lost_cfg.keep_radius)
        elif topic == "/xrdt/goal":
            pos, q = msg.pose.position, msg.pose.orientation
            yaw_given = abs(q.w) < 1.0 - 1e-9 or q.z != 0.0
            goal = np.array([pos.x, pos.y, q.yaw()] if yaw_given else [pos.x, pos.y])
            self.goal = goal
            self.goal_client = client
            self.operator_lost = False
        elif topic == "/xrdt/strategy":  # the hub has checked the name
            self.strategy = msg.name
        elif topic.startswith("/headset/"):
            hid = topic.split("/")[2]
            kind = topic.split("/")[3]
            if kind == "pose":
                key = f"headset/{hid}"
                yaw = msg.pose.orientation.yaw()
                self._room_for(client, [key])
                t = self._hub_time(client, msg.header, receive)
                p = msg.pose.position
                self._person(key, key, client).add(t, p.x, p.y, yaw, sent=msg.header.stamp.to_sec())
                self.arrivals.setdefault(hid, deque(maxlen=ARRIVALS)).append(receive)
                if self.regions:
                    self._carve_view(hid, np.array([p.x, p.y]), yaw)
                return
            value: Any
            if kind == "gaze":
                ok = msg.valid and msg.u is not None and msg.v is not None
                value = (float(msg.u), float(msg.v)) if ok else None
            elif kind == "keypoints":
                kp = [[(k.x, k.y) for k in person.keypoints] for person in msg.people]
                value = np.array(kp, dtype=np.float64).reshape(-1, 17, 2)
            elif kind == "segmentation":
                value = msg.pixels()
            elif kind == "camera_info":
                value = msg
            else:
                return
            frame = self.headsets.setdefault(hid, HeadsetFrame())
            field_name = {"camera_info": "camera"}.get(kind, kind)
            setattr(frame, field_name, value)

    def _carve_view(self, hid: str, xy: np.ndarray, yaw: float) -> None:
        """A headset that sees nobody (its newest keypoints list no one) vouches that its field
        of view is empty, out to `view_range`; one that sees people vouches for nothing, as it
        does not say where they stand."""
        frame = self.headsets.get(hid)
        if frame is None or frame.camera is None or frame.keypoints is None:
            return  # what it sees is not known yet
        if len(frame.keypoints):
            return
        cam = frame.camera
        fov = 2.0 * math.atan(cam.width / (2.0 * cam.k[0]))
        for region in self.regions.values():
            region.carve_view(xy, yaw, fov, self.lost_cfg.view_range)

    def _carve_scan(self, msg: Any, pose: np.ndarray) -> None:
        """Cells the robot's beams crossed are observed empty: taken off every lost region."""
        rng = np.array([msg.range_max if v is None else v for v in msg.ranges], dtype=np.float64)
        ang = msg.angle_min + msg.angle_increment * np.arange(len(rng)) + pose[2]
        # Below range_min the beam saw nothing it can vouch for; above range_max, no return.
        valid = rng >= msg.range_min
        rng = np.minimum(rng, msg.range_max)
        for region in self.regions.values():
            region.carve_scan(pose[:2], ang[valid], rng[valid])

    def set_estop(self, on: bool) -> None:
        self.estop = on

    def client_left(self, client: str) -> None:
        """A client disconnected; if it set the goal, the operator is lost (the robot holds
        until a connected client sends a goal). Its people stay: they become lost when their
        observations age (a headset that disconnects does not take its wearer away)."""
        self.clocks.pop(client, None)
        if self.goal is not None and client == self.goal_client:
            self.operator_lost = True

    def clear_lost(self, ids: list[int] | None, t: float, why: str) -> list[int]:
        """Take lost people out of the twin (ids None or []: every lost person); the ids of
        those taken out. ValueError naming an id that is not a lost person."""
        lost = {self.ids[k]: k for k in self.regions}
        if ids:
            wrong = sorted(set(ids) - set(lost))
            if wrong:
                raise ValueError(
                    f"not lost: {', '.join(map(str, wrong))} (lost now: "
                    f"{', '.join(map(str, sorted(lost))) or 'none'}); nothing cleared"
                )
            chosen = sorted(set(ids))
        else:
            chosen = sorted(lost)
        for tid in chosen:
            self._forget(lost[tid], t, why)
        return chosen

    def _forget(self, key: str, t: float, why: str) -> None:
        self.regions.pop(key, None)
        self.people.pop(key, None)
        self.owner.pop(key, None)
        # The stream's id stays its own: the same headset or tracker track seen again later
        # is tracked under it again.
        self.lost_log.append((t, self.ids[key], why))

    def snapshot(self, t: float, commit: bool = True) -> Snapshot:
        """The twin at hub time t. commit=True (a tick's start) numbers the tick, grows the lost
        people's regions and drops those observed empty; commit=False (the watchdog's look
        between ticks) changes nothing, so replaying the ticks alone rebuilds the same state."""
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
        lost: dict[int, LostView] = {}
        robot_xy = None if robot is None else robot[:2]
        for key in list(self.people):
            stream = self.people[key]
            tid = self.ids[key]
            last_t = stream.times[-1]
            if t - last_t > self.person_max_age:
                region = self.regions.get(key)
                if region is None:
                    last = np.array(stream.xy[-1])
                    region = LostRegion(self.world, last, last_t, t, self.lost_cfg, stream.source)
                    if commit:
                        self.regions[key] = region
                elif commit:
                    region.grow(t)
                view = region.view(robot_xy, t)
                if view.cells == 0:
                    if commit:
                        self._forget(key, t, "observed empty")
                    continue
                lost[tid] = view
                continue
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
        if commit and len(self.regions) > self.lost_cfg.max_lost:
            # Beyond the cap the longest lost go first, and the log says so.
            for key in sorted(self.regions, key=lambda k: self.regions[k].since)[
                : len(self.regions) - self.lost_cfg.max_lost
            ]:
                self._forget(key, t, f"more than {self.lost_cfg.max_lost} lost people")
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
            lost=lost,
        )
        if commit:
            self.tick += 1
        return snap


def state_for(cfg: Any, world: World | None = None) -> TwinState:
    """The twin state of a hub config (`twin.config.HubConfig`), live and in replay alike;
    world: the scenario's (loaded from the config when not given)."""
    if world is None:
        from xrdt.sim.scenario import load_scenario

        world = load_scenario(cfg.scenario).sample(cfg.seed, cfg.peds).world
    state = TwinState(
        cfg.max_extrapolation,
        cfg.watchdog.person_max_age,
        cfg.watchdog.lost,
        world,
        people_cap=cfg.max_people,
        per_source_cap=cfg.max_people_per_client,
    )
    state.strategy = cfg.strategy
    return state
