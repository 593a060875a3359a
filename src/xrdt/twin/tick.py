"""One tick of the twin: snapshot → predictor → planner → the messages the hub publishes.

`TickEngine.step` is the only place the live hub and `xrdt replay` plan: the same snapshots in
the same order give the same plans and commands (the planner's warm start and the predictor's
tracks are the engine's state). The engine holds no network code and no planner math.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch

from xrdt.twin import messages as m
from xrdt.twin.config import HubConfig
from xrdt.twin.lost import lost_prediction
from xrdt.twin.state import Snapshot
from xrdt.twin.strategies import GoalPolicy, Strategy, by_name, load_strategies
from xrdt.types import Prediction

LOST_STD = 0.1  # m: the spread of a lost person's prediction at their region's edge


@dataclass
class TickOutput:
    """What a tick decided: the planner's command [v, ω] clamped to the robot's limits, the plan
    (N+1, 3), per-person predictions and risks, and the tick's compute time (ms)."""

    tick: int
    t: float
    planned: np.ndarray  # (2,)
    plan: np.ndarray  # (N+1, 3), empty (0, 3) when not planning
    track_ids: list[int]
    mean: np.ndarray  # (H, N, 2)
    cov: np.ndarray | None  # (H, N, 2, 2)
    risk: list[float]
    status: str  # "planning", "no goal", "no odometry", "goal reached"
    compute_ms: float
    rollouts: np.ndarray | None = None  # (32, N+1, 2) float32: sampled rollouts, thinned
    samples: int = 0  # the planner's samples this tick (0: it did not plan)
    lost_ids: list[int] = field(default_factory=list)  # those of track_ids the twin lost


def clamp(u: np.ndarray, limits: Any) -> np.ndarray:
    """[v, ω] within the robot's limits whatever the planner says (NaN → 0)."""
    v, w = (float(x) if math.isfinite(float(x)) else 0.0 for x in u)
    return np.array(
        [min(max(v, limits.v_min), limits.v_max), min(max(w, -limits.omega_max), limits.omega_max)]
    )


class TickEngine:
    """The predictor and planner of a hub config, stepped once per tick, following the
    strategy the twin's state names (`Snapshot.strategy`, twin/strategies.py)."""

    def __init__(self, cfg: HubConfig) -> None:
        from xrdt.experiments.predictors import LIVE_PREDICTORS, LiveSetup
        from xrdt.planning import PLANNERS
        from xrdt.robot import ROBOTS, Unicycle
        from xrdt.sim.scenario import load_scenario

        torch.set_num_threads(cfg.threads)
        self.cfg = cfg
        self.trial = load_scenario(cfg.scenario).sample(cfg.seed, cfg.peds)
        self.base_world = self.world = self.trial.world
        self.robot = Unicycle(ROBOTS.get(cfg.robot))
        self.strategies = load_strategies(cfg.strategies)
        self.strategy: Strategy | None = None  # None: the hub's planner configuration as is
        self.policy: GoalPolicy | None = None
        self._make_planner = lambda world: PLANNERS.get(cfg.method)(
            self.planner_config(), world=world, seed=cfg.seed, robot=self.robot, device=cfg.device
        )
        if cfg.strategy is not None:
            self.strategy = by_name(self.strategies, cfg.strategy)
        self.planner = self._make_planner(self.world)
        self._set_policy()
        self._env_version = 0
        self.world_rebuild_ms: float | None = None  # the last rebuild for sensed obstacles
        setup = LiveSetup(cfg.scenario, self.trial, cfg.seed, cfg.atlas_run)
        self.predictor, _ = LIVE_PREDICTORS.get(cfg.predictor).build(setup)
        self.horizon = self.planner.config.horizon
        self.dt = self.planner.config.dt
        self._last_goal: np.ndarray | None = None

    def planner_config(self) -> Any:
        """The hub's planner configuration with the current strategy's overrides."""
        base = self.cfg.mppi_config()
        return base if self.strategy is None else self.strategy.planner_config(base)

    def _set_policy(self) -> None:
        s = self.strategy
        self.policy = (
            None
            if s is None or s.behaviour == "go"
            else GoalPolicy(s, 1, self.world, self.robot.radius)
        )

    def warm_up(self) -> None:
        """Plan once on a scratch problem (a person 2 m ahead of a robot at the origin) and
        forget it: the first real tick then pays no first-call costs. The planner's noise
        streams are restored and it is reset, so the ticks after are those of a fresh engine."""
        p = self.planner
        streams = [g.get_state() for g in p.generators]
        N = self.horizon
        t = np.arange(1, N + 1)[:, None] * self.dt
        mean = np.array([2.0, 0.3]) + t * np.array([-0.5, 0.0])
        cov = np.broadcast_to(np.eye(2) * 0.04, (N, 2, 2))
        try:
            p.step(np.zeros(3), np.array([1.0, 0.0]), Prediction(mean=mean[None], cov=cov[None]))
        finally:
            for g, s in zip(p.generators, streams, strict=True):
                g.set_state(s)
            p.reset()

    def _use_strategy(self, name: str | None) -> None:
        """The planner follows strategy `name` from this tick (None: none)."""
        self.strategy = None if name is None else by_name(self.strategies, name)
        self.planner = self._make_planner(self.world)
        self._set_policy()
        self._last_goal = None

    def _goal(self, snap: Snapshot, mean: np.ndarray) -> tuple[np.ndarray, bool]:
        """The planner's goal this tick: the operator's, or the strategy's target (and whether
        it is a local one), from the people's positions and velocities the prediction implies."""
        assert snap.goal is not None and snap.robot is not None
        if self.policy is None:
            return snap.goal, False
        H = mean.shape[0]
        vel = (mean[:, 1] - mean[:, 0]) / self.dt if H and mean.shape[1] > 1 else np.zeros((H, 2))
        pos = mean[:, 0] - vel * self.dt if H else np.zeros((0, 2))
        g = self.policy.goals(snap.robot[None, :3], snap.goal, pos[None], vel[None])[0]
        local = bool(self.policy.local[0])
        return (g[:2] if np.isnan(g[2]) else g), local

    def _sync_world(self, snap: Snapshot) -> None:
        """Sensed obstacles changed (twin/environment.py): the planner gets the scenario's world
        plus them (a new signed-distance field, passages, guide; the warm start is lost)."""
        from xrdt.twin.environment import world_with

        t0 = time.perf_counter()
        world = world_with(self.base_world, snap.obstacles)
        # In the tick, not beside it: the tick at which the new world applies is then the same
        # in `xrdt replay`. The signed-distance grid samples only the new polygons
        # (geometry._grid_values); the tick that rebuilds may still miss its deadline, and the
        # watchdog holds the robot for it.
        self.planner = self._make_planner(world)
        self.world_rebuild_ms = 1e3 * (time.perf_counter() - t0)
        self.world = world  # last: a reader that sees the new world sees its rebuild done
        self._set_policy()
        self._last_goal = None
        self._env_version = snap.env_version

    def step(self, snap: Snapshot) -> TickOutput:
        t0 = time.perf_counter()
        if snap.env_version != self._env_version:
            self._sync_world(snap)
        current = None if self.strategy is None else self.strategy.name
        if snap.strategy != current and snap.strategy is not None:
            self._use_strategy(snap.strategy)
        N = self.horizon
        if snap.people:
            ego = {k: v for k, v in snap.ego.items() if k in snap.people}
            self.predictor.observe(snap.t, snap.people, ego=ego or None)
        pred = self.predictor.predict(N, self.dt)
        ids = list(self.predictor.track_ids())
        mean = np.asarray(pred.mean, dtype=np.float64)[..., :2]
        cov = None if pred.cov is None else np.asarray(pred.cov, dtype=np.float64)
        lost_ids: list[int] = []
        # The predictor's tracks of people the twin no longer sees (lost, or cleared by an
        # operator) are dropped: a lost person is planned around from where they could be
        # (twin/lost.py), and a cleared one not at all (a track frozen where they were last
        # seen once stopped the robot in an empty corridor).
        keep = [h for h, tid in enumerate(ids) if tid in snap.people]
        if len(keep) != len(ids) or snap.lost:
            robot_xy = snap.robot[:2] if snap.robot is not None else np.zeros(2)
            extra = [
                lost_prediction(v, robot_xy, N, self.dt, self.cfg.watchdog.lost.speed, LOST_STD)
                for _, v in sorted(snap.lost.items())
            ]
            lost_ids = sorted(snap.lost)
            mean = np.concatenate([mean[keep], *[e[0][None] for e in extra]]).reshape(-1, N, 2)
            base_cov = np.zeros((len(keep), N, 2, 2)) if cov is None else cov[keep]
            cov = np.concatenate([base_cov, *[e[1][None] for e in extra]]).reshape(-1, N, 2, 2)
            ids = [ids[h] for h in keep] + lost_ids
            pred = Prediction(mean=mean, cov=cov)
        planned, plan, risk = np.zeros(2), np.zeros((0, 3)), [0.0] * len(ids)
        rollouts = None
        samples = 0
        if snap.robot is None:
            status = "no odometry"
        elif snap.goal is None:
            status = "no goal"
        elif np.linalg.norm(snap.robot[:2] - snap.goal[:2]) < self.cfg.goal_tolerance:
            status = "goal reached"
        else:
            status = "planning"
            if self._last_goal is None or not np.array_equal(self._last_goal, snap.goal):
                self.planner.reset()  # a new goal: no warm start towards the old one
                self._last_goal = snap.goal.copy()
            goal, local = self._goal(snap, mean)
            k = None
            if snap.samples is not None:  # the hub's budget (twin/anytime.py), clamped as valid
                k = min(self.planner.config.num_samples,
                        max(int(snap.samples), self.planner.structured_rows + 1))  # fmt: skip
            out = self.planner.step(snap.robot[:3], goal, pred, local_goal=local, samples=k)
            samples = int(out.info["samples"])
            planned = clamp(out.control.detach().cpu().double().numpy(), self.robot.limits)
            plan = out.trajectory.detach().cpu().double().numpy()
            risk = [float(r) for r in out.info.get("risk", risk)]
            if "rollouts" in out.info:
                rollouts = out.info["rollouts"].detach().cpu().float().numpy()
        return TickOutput(
            tick=snap.tick,
            t=snap.t,
            planned=planned,
            plan=plan,
            track_ids=ids,
            mean=mean,
            cov=cov,
            risk=risk,
            status=status,
            compute_ms=1e3 * (time.perf_counter() - t0),
            rollouts=rollouts,
            samples=samples,
            lost_ids=lost_ids,
        )


# ---- the messages of a tick -------------------------------------------------------------


def _header(t: float) -> m.Header:
    return m.Header(stamp=m.Time.of(t), frame_id="map")


def twist(u: np.ndarray) -> dict[str, Any]:
    return {
        "linear": {"x": float(u[0]), "y": 0.0, "z": 0.0},
        "angular": {"x": 0.0, "y": 0.0, "z": float(u[1])},
    }


def plan_msg(out: TickOutput, dt: float) -> dict[str, Any]:
    poses = [
        m.PoseStamped(
            header=_header(out.t + k * dt),
            pose=m.Pose(
                position=m.Vector3(x=float(s[0]), y=float(s[1])),
                orientation=m.Quaternion.of_yaw(float(s[2])),
            ),
        )
        for k, s in enumerate(out.plan)
    ]
    return m.Path(header=_header(out.t), poses=poses).model_dump()


def predictions_msg(out: TickOutput, dt: float) -> dict[str, Any]:
    preds = []
    for h, tid in enumerate(out.track_ids):
        if tid in out.lost_ids:  # not a prediction of where they walk: drawn as a region
            continue
        cov = out.cov[h] if out.cov is not None else np.zeros((out.mean.shape[1], 2, 2))
        preds.append(
            m.PersonPrediction(
                id=tid,
                t0=out.t,
                dt=dt,
                means=out.mean[h].tolist(),
                covariances=cov.reshape(-1, 4).tolist(),
            )
        )
    return m.PredictionArray(header=_header(out.t), predictions=preds).model_dump()


ROBOT_BLUE = {"r": 0.12, "g": 0.47, "b": 0.71, "a": 1.0}
HELD_RED = {"r": 0.8, "g": 0.1, "b": 0.1, "a": 1.0}
PERSON_ORANGE = {"r": 1.0, "g": 0.5, "b": 0.05, "a": 1.0}
ELLIPSE_ORANGE = {"r": 1.0, "g": 0.5, "b": 0.05, "a": 0.35}
LOST_MAGENTA = {"r": 0.85, "g": 0.1, "b": 0.75, "a": 0.9}


def _xyz(x: float, y: float, z: float = 0.0) -> dict[str, float]:
    return {"x": float(x), "y": float(y), "z": float(z)}


def _overlay(
    id: str,
    kind: str,
    points: list[dict[str, float]] | None = None,
    size: dict[str, float] | None = None,
    angle: float = 0.0,
    color: dict[str, float] | None = None,
    text: str = "",
) -> dict[str, Any]:
    """One `m.Overlay` as its JSON layout, every field present as `model_dump` gives it."""
    return {
        "id": id,
        "kind": kind,
        "points": points or [],
        "size": size or _xyz(0, 0),
        "angle": float(angle),
        "color": dict(color or {"r": 1.0, "g": 1.0, "b": 1.0, "a": 1.0}),
        "text": text,
    }


def overlays_msg(out: TickOutput, snap: Snapshot, radius: float, held: bool) -> dict[str, Any]:
    """The AR layer: the robot's plan and footprint, each person's predicted path with its 2σ
    ellipse at the end of the horizon, and a status label (`m.OverlayArray`'s layout).

    Built as plain dicts: it is on the path from a tick's start to what the headsets draw, and
    validating ~400 points through pydantic models took 1.2 ms of it (tests/twin check the
    layout against `m.OverlayArray`)."""
    ov: list[dict[str, Any]] = []
    if len(out.plan):
        pts = [_xyz(x, y) for x, y in out.plan[:, :2].tolist()]
        ov.append(_overlay("robot/plan", "path", pts, color=ROBOT_BLUE))
    if snap.robot is not None:
        r = snap.robot
        ov.append(
            _overlay(
                "robot/footprint",
                "box",
                [_xyz(r[0], r[1])],
                size=_xyz(2 * radius, 2 * radius, 0.4),
                angle=float(r[2]),
                color=HELD_RED if held else ROBOT_BLUE,
            )
        )
    for tid, lost in sorted(snap.lost.items()):
        # Where a lost person could be: the region's outline, closed, and a label at the place
        # they were last seen.
        ring = lost.outline.tolist()
        pts = [_xyz(x, y) for x, y in ring + ring[:1]]
        ov.append(_overlay(f"lost/{tid}/region", "path", pts, color=LOST_MAGENTA))
        x, y = lost.last.tolist()
        text = f"lost {snap.t - lost.since:.0f} s"
        ov.append(_overlay(f"lost/{tid}/label", "label", [_xyz(x, y)], color=LOST_MAGENTA,
                           text=text))  # fmt: skip
    for h, tid in enumerate(out.track_ids):
        if tid in out.lost_ids:
            continue
        path = out.mean[h]
        pts = [_xyz(x, y) for x, y in path[:, :2].tolist()]
        ov.append(_overlay(f"person/{tid}/path", "path", pts, color=PERSON_ORANGE))
        if out.cov is not None and len(path):
            vals, vecs = np.linalg.eigh(out.cov[h, -1])
            ov.append(
                _overlay(
                    f"person/{tid}/2sigma",
                    "ellipse",
                    [_xyz(path[-1, 0], path[-1, 1])],
                    size=_xyz(2 * math.sqrt(max(vals[1], 0.0)), 2 * math.sqrt(max(vals[0], 0.0))),
                    angle=float(math.atan2(vecs[1, 1], vecs[0, 1])),
                    color=ELLIPSE_ORANGE,
                )
            )
    ov.append(_overlay("status", "label", text="HOLD" if held else out.status))
    return {"header": _header(out.t).model_dump(), "overlays": ov}


def state_msg(
    out: TickOutput,
    snap: Snapshot,
    command: np.ndarray,
    reasons: list[str],
    tick_ms: float,
    misses: int,
    slow: list[str] | None = None,
    speed_limit: float | None = None,
) -> dict[str, Any]:
    """`m.TwinState` of a tick: reasons hold the robot; slow (with speed_limit, m/s) cap it."""
    robot = None
    if snap.robot is not None:
        r = snap.robot
        robot = m.TwinRobot(
            x=float(r[0]), y=float(r[1]), yaw=float(r[2]), v=float(r[3]), omega=float(r[4]),
            age=float(snap.robot_age),
        )  # fmt: skip
    people = [
        m.TwinPerson(
            id=tid,
            x=float(p[0]),
            y=float(p[1]),
            source=snap.sources[tid],
            age=float(snap.ages[tid]),
            stamp=float(snap.sent[tid]),
        )
        for tid, p in sorted(snap.people.items())
    ]
    lost = [
        m.LostPerson(
            id=tid,
            source=v.source,
            x=float(v.last[0]),
            y=float(v.last[1]),
            since=float(v.since),
            unseen_s=float(snap.t - v.since),
            distance=float(v.distance) if math.isfinite(v.distance) else -1.0,
            region=v.outline.tolist(),
        )
        for tid, v in sorted(snap.lost.items())
    ]
    state = "hold" if reasons else ("slow" if slow else "ok")
    return m.TwinState(
        header=_header(out.t),
        tick=out.tick,
        robot=robot,
        people=people,
        lost=lost,
        goal=None if snap.goal is None else [float(x) for x in snap.goal],
        risk=out.risk,
        command=[float(command[0]), float(command[1])],
        planned=[float(out.planned[0]), float(out.planned[1])],
        watchdog=m.Watchdog(
            state=state,
            reasons=[*reasons, *(slow or [])],
            speed_limit=speed_limit if state == "slow" else None,
        ),
        estop=snap.estop,
        tick_ms=tick_ms,
        deadline_misses=misses,
        samples=out.samples,
    ).model_dump()
