"""VR-DT: what the robot would do under each candidate strategy, simulated from the live twin.

`run_whatif` clones the twin (`TwinView`: the robot, the people with their predicted
distributions, the world with its sensed obstacles) and, for every strategy
(`twin/strategies.py`), simulates `duration` seconds `rollouts` times: the people start from
states drawn from the predictor's distribution (the position from its first step, the walking
velocity from its last) and move by the scenario's crowd model, reacting to the simulated robot;
the robot is the hub's planner with the strategy's configuration and goal, replanning every
`replan_every` steps with `samples` sampled sequences and seeing constant-velocity predictions of
the simulated people with the twin's predicted covariances. All rollouts of all strategies run as
one batch (`MPPIPlanner.step_batch`, `sim/crowd_batch.py`): one planner call per planner
configuration (strategies differing only in the lane's side share one) per replan and one crowd
step per step, whatever the number of rollouts.

Per strategy it returns the time to the goal, the closest distance to anyone, the probability of
coming within the collision distance (the chance constraint's event), and the delay caused to
people, each with a 95% confidence interval over the rollouts, and a rank by `score`.
"""

from __future__ import annotations

import math
import time
import zlib
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch
from pydantic import BaseModel, ConfigDict, Field
from scipy import stats

from xrdt.geometry import World
from xrdt.planning.config import MPPIConfig
from xrdt.robot import Unicycle
from xrdt.sim.crowd_batch import CrowdBatch
from xrdt.sim.pedestrians import Walker
from xrdt.twin.strategies import GoalPolicy, Strategy
from xrdt.types import Prediction


class WhatIfConfig(BaseModel):
    """How the what-if service simulates (`HubConfig.whatif`, `xrdt whatif`)."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    duration: float = Field(10.0, gt=0, le=120, description="simulated time per rollout, s")
    rollouts: int = Field(16, ge=2, le=256, description="M rollouts per strategy")
    samples: int = Field(
        64,
        ge=8,
        description="K of the simulated planner (the live one keeps its own): fewer samples "
        "than the live planner's 1024 keep 4 strategies × 16 rollouts within a second",
    )
    replan_every: int = Field(
        5,
        ge=1,
        le=10,
        description="the simulated robot replans every this many 0.1 s steps, following its "
        "plan in between (the live one replans every step): every 5 (2 Hz) keeps 4 strategies "
        "× 16 rollouts of 10 s near a second on 2 CPU cores (benchmarks/whatif_agreement.py "
        "measures how well the rollouts then predict the live robot)",
    )
    human_model: str = Field("social_force", description="a name of sim.CROWDS")
    plan_aware: bool = Field(False, description="the simulated people see the robot's plan")
    seed: int = Field(0, description="rollouts' random draws")
    goal_tolerance: float = Field(0.3, gt=0, description="goal reached within this, m")
    risk_weight: float = Field(
        30.0, ge=0, description="score: seconds per unit of contact probability"
    )
    delay_weight: float = Field(1.0, ge=0, description="score: seconds per person-second delay")
    threads: int | None = Field(
        1,
        ge=1,
        description="torch threads of the simulation (None: torch's default); the hub runs "
        "it beside its tick, so one by default",
    )
    actuation_noise: tuple[float, float] = Field(
        (0.02, 0.05), description="std of the applied (v, ω) per step, m/s and rad/s"
    )


@dataclass
class TwinView:
    """The twin as the what-if service clones it (hub clock, map frame, SI units).

    robot (5,) x, y, yaw, v, ω; goal (2,) or (3,); people (H, 2) positions now; mean (H, N, 2),
    cov (H, N, 2, 2) or None: the predictor's distribution at steps dt … N dt; track_ids (H,);
    world: the scenario's walls with the sensed obstacles."""

    t: float
    robot: np.ndarray
    goal: np.ndarray
    people: np.ndarray
    mean: np.ndarray
    cov: np.ndarray | None
    track_ids: list[int]
    world: World
    dt: float = 0.1


@dataclass
class Interval:
    mean: float
    lo: float
    hi: float

    def as_dict(self) -> dict[str, float]:
        return {"mean": self.mean, "lo": self.lo, "hi": self.hi}


def mean_ci(x: np.ndarray, level: float = 0.95) -> Interval:
    """The mean of x with its t-distribution confidence interval (degenerate for n < 2)."""
    x = np.asarray(x, dtype=np.float64)
    m = float(x.mean())
    if len(x) < 2 or float(x.std()) == 0.0:
        return Interval(m, m, m)
    half = float(stats.t.ppf(0.5 + level / 2, len(x) - 1) * x.std(ddof=1) / math.sqrt(len(x)))
    return Interval(m, m - half, m + half)


def proportion_ci(k: int, n: int, level: float = 0.95) -> Interval:
    """k of n with its Wilson score interval."""
    ci = stats.binomtest(int(k), int(n)).proportion_ci(confidence_level=level, method="wilson")
    return Interval(k / n, float(ci.low), float(ci.high))


@dataclass
class StrategyOutcome:
    """One strategy's rollouts, summarised (times s, distances m)."""

    strategy: Strategy
    time_to_goal: Interval  # timeouts count as duration + remaining distance / v_max
    reached: float  # fraction of rollouts that reached the goal
    spread: tuple[float, float]  # the rollouts' 5th and 95th percentile time to goal
    min_distance: Interval  # centre distance to the closest person
    contact: Interval  # P(closer than the collision distance at some step)
    people_delay: Interval  # person-seconds lost against walking freely
    score: float
    rank: int = 0
    person: int | None = None  # track id of the person the robot comes closest to
    crossing: tuple[float, float, float] | None = None  # (s from now, x, y) of that approach
    path: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))  # mean robot path
    times: np.ndarray = field(default_factory=lambda: np.zeros(0))  # per rollout, s

    def as_dict(self) -> dict[str, Any]:
        return {
            "name": self.strategy.name,
            "description": self.strategy.description,
            "behaviour": self.strategy.behaviour,
            "rank": self.rank,
            "score": self.score,
            "time_to_goal": self.time_to_goal.as_dict(),
            "reached": self.reached,
            "spread": list(self.spread),
            "min_distance": self.min_distance.as_dict(),
            "contact": self.contact.as_dict(),
            "people_delay": self.people_delay.as_dict(),
            "person": self.person,
            "crossing": None if self.crossing is None else list(self.crossing),
            "path": self.path.tolist(),
        }


@dataclass
class WhatIfResult:
    t: float  # the twin's time the rollouts start from
    config: WhatIfConfig
    outcomes: list[StrategyOutcome]  # ranked, best first
    wall_ms: float
    sigma: float  # the chance constraint's risk level, for comparison with `contact`

    @property
    def best(self) -> StrategyOutcome:
        return self.outcomes[0]

    def outcome(self, name: str) -> StrategyOutcome:
        for o in self.outcomes:
            if o.strategy.name == name:
                return o
        raise KeyError(name)

    def as_dict(self) -> dict[str, Any]:
        return {
            "t": self.t,
            "duration": self.config.duration,
            "rollouts": self.config.rollouts,
            "samples": self.config.samples,
            "sigma": self.sigma,
            "wall_ms": self.wall_ms,
            "strategies": [o.as_dict() for o in self.outcomes],
        }


def _walkers(view: TwinView, rng: np.random.Generator, cfg: WhatIfConfig) -> list[list[Walker]]:
    """Each rollout's people, drawn from the predictor's distribution: the start from its first
    step, the velocity from the draw at its last step, walking on at that velocity."""
    H, N = view.mean.shape[:2]
    worlds = []
    for _ in range(cfg.rollouts):
        ws = []
        for h in range(H):
            start, end = view.mean[h, 0].copy(), view.mean[h, -1].copy()
            if view.cov is not None:
                start = rng.multivariate_normal(start, _psd(view.cov[h, 0]))
                end = rng.multivariate_normal(end, _psd(view.cov[h, -1]))
            vel = (end - start) / ((N - 1) * view.dt)
            speed = float(np.linalg.norm(vel))
            if speed < 0.2:  # standing: stays where they are
                ws.append(Walker(start=start, waypoints=start[None], speed=0.5))
                continue
            route = _route(view.world, start, vel / speed, speed * (cfg.duration + 5.0))
            ws.append(
                Walker(start=start, waypoints=route, speed=min(speed, 2.5),
                       plan_aware=cfg.plan_aware)
            )  # fmt: skip
        worlds.append(ws)
    return worlds


def _psd(c: np.ndarray) -> np.ndarray:
    c = 0.5 * (c + c.T)
    w, v = np.linalg.eigh(c)
    return (v * np.clip(w, 1e-8, None)) @ v.T


def _route(world: World, start: np.ndarray, unit: np.ndarray, reach: float) -> np.ndarray:
    """(W, 2) waypoints of a person walking on from start along unit for `reach` m: straight,
    and where that line comes within 0.4 m of a wall, on along the wall (the direction's part
    along it). A drawn velocity a few degrees off a corridor's axis otherwise ends the walk at
    the wall after a few metres, and the person stood there for the rest of the rollout."""
    first = _free_along(world, start, unit, reach)
    left = reach - float(np.linalg.norm(first - start))
    if left < 0.5 or not world.polygons:
        return first[None]
    h = 0.05  # the wall's normal at the stop, by central differences of the signed distance
    probe = first[None] + h * np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]])
    d = world.sdf(probe).numpy()
    n = np.array([d[0] - d[1], d[2] - d[3]])
    n /= max(float(np.linalg.norm(n)), 1e-9)
    along = unit - float(unit @ n) * n
    if float(np.linalg.norm(along)) < 0.3:  # walking into the wall head-on: they stop there
        return first[None]
    along /= float(np.linalg.norm(along))
    second = _free_along(world, first, along, left)
    return np.stack((first, second)) if float(np.linalg.norm(second - first)) > 0.3 else first[None]


def _free_along(world: World, start: np.ndarray, unit: np.ndarray, reach: float) -> np.ndarray:
    """The farthest point up to `reach` m from start along unit that is 0.4 m clear of walls."""
    if not world.polygons:
        return start + reach * unit
    ts = np.linspace(0.0, reach, 64)
    pts = start[None] + ts[:, None] * unit[None]
    free = world.sdf(pts).numpy() > 0.4
    blocked = np.nonzero(~free)[0]
    last = blocked[0] - 1 if len(blocked) else len(ts) - 1
    return pts[max(last, 0)]


def run_whatif(
    view: TwinView,
    strategies: list[Strategy],
    cfg: WhatIfConfig,
    planner_config: MPPIConfig,
    method: str = "ha-mppi",
    robot: Unicycle | None = None,
    device: str = "cpu",
) -> WhatIfResult:
    """Simulate every strategy `cfg.rollouts` times from the twin `view` (module docstring)."""
    threads = torch.get_num_threads()
    if cfg.threads is not None:
        torch.set_num_threads(cfg.threads)
    try:
        return _run(view, strategies, cfg, planner_config, method, robot, device)
    finally:
        torch.set_num_threads(threads)


def _run(
    view: TwinView,
    strategies: list[Strategy],
    cfg: WhatIfConfig,
    planner_config: MPPIConfig,
    method: str,
    robot: Unicycle | None,
    device: str,
) -> WhatIfResult:
    from xrdt.planning import PLANNERS

    t0 = time.perf_counter()
    if not strategies:
        raise ValueError("the what-if service needs at least one strategy")
    robot = robot if robot is not None else Unicycle()
    lim = robot.limits
    S, M = len(strategies), cfg.rollouts
    B = S * M
    dt = view.dt
    rng = np.random.default_rng(cfg.seed)
    base = planner_config.model_copy(update={"num_samples": cfg.samples})
    # One batched planner per distinct configuration, over the rollouts of its strategies;
    # the lane's side is given per problem (`step_batch`'s sides), so pass left and pass right
    # share one.
    groups: dict[str, list[int]] = {}
    configs: dict[str, MPPIConfig] = {}
    sides = np.ones(B)
    for i, s in enumerate(strategies):
        c = s.planner_config(base)
        lane = c.cost_params["lane"]
        sides[i * M : (i + 1) * M] = -1.0 if lane.side == "left" else 1.0
        c = c.model_copy(update={"cost_params": {**c.cost_params, "lane": lane.model_copy(
            update={"side": "right"})}})  # fmt: skip
        key = c.model_dump_json()
        configs[key] = c
        groups.setdefault(key, []).append(i)
    planners = []
    # Each rollout's streams follow from the seed and its strategy's name, not from which other
    # strategies share the call (their results still differ in the last bits of a batch).
    streams = [_stream(cfg.seed, s.name) for s in strategies]
    for key, idx in groups.items():
        rows = np.concatenate([np.arange(i * M, (i + 1) * M) for i in idx])
        seeds = [streams[i] * 1000 + k for i in idx for k in range(M)]
        p = PLANNERS.get(method)(configs[key], world=view.world, seed=seeds, robot=robot,
                                 device=device, batch=len(rows))  # fmt: skip
        p.warm_start(view.robot[3:5])  # the clone drives on as the robot does now
        planners.append((p, rows))
    N = base.horizon
    H = view.mean.shape[0]
    walkers = _walkers(view, rng, cfg)
    crowd = CrowdBatch([ws for _ in strategies for ws in walkers], view.world, cfg.human_model)
    if crowd.joint is not None:  # start at the drawn velocities, not from rest
        start = np.stack([[w.start for w in ws] for ws in walkers]).reshape(M, H, 2)
        vel0 = _start_velocities(walkers)
        crowd.set_state(np.tile(start, (S, 1, 1)), np.tile(vel0, (S, 1, 1)))
    policies = [GoalPolicy(s, M, view.world, robot.radius) for s in strategies]
    noise_rngs = [np.random.default_rng(x) for x in streams]
    goal = np.asarray(view.goal, dtype=np.float64)
    state = np.tile(view.robot[:3], (B, 1)).astype(np.float64)
    steps = max(1, round(cfg.duration / dt))
    cov_t = None if view.cov is None else torch.as_tensor(view.cov[:, :N])
    controls = np.zeros((B, N, 2))
    traj = np.repeat(state[:, None], N + 1, axis=1)
    done_at = np.full(B, np.nan)
    min_d = np.full(B, np.inf)
    contact = np.zeros(B, dtype=bool)
    closest = np.full((B, 4), np.nan)  # (t, x, y, person index) of the closest approach
    path = np.zeros((B, steps // 5 + 1, 2))
    p0 = crowd.pos.copy()
    safety = robot.radius + base.human_radius
    for k in range(steps):
        pos, vel = crowd.pos, crowd.vel
        if k % cfg.replan_every == 0:
            goals = np.concatenate(
                [policies[i].goals(state[i * M : (i + 1) * M], goal, pos[i * M : (i + 1) * M],
                                   vel[i * M : (i + 1) * M]) for i in range(S)]
            )  # fmt: skip
            local = np.concatenate([policy.local for policy in policies])
            ts = dt * np.arange(1, N + 1)
            mean = pos[:, :, None] + vel[:, :, None] * ts[None, None, :, None]  # (B, H, N, 2)
            for p, rows in planners:
                cov = None if cov_t is None else cov_t.expand(len(rows), *cov_t.shape)
                pred = Prediction(mean=mean[rows], cov=cov)
                out = p.step_batch(state[rows], goals[rows], pred, local_goals=local[rows],
                                   sides=sides[rows], advance=cfg.replan_every)  # fmt: skip
                controls[rows] = out.controls.double().cpu().numpy()
                traj[rows] = out.trajectory.double().cpu().numpy()
        u = controls[:, k % cfg.replan_every].copy()
        moving = np.isnan(done_at)
        u[~moving] = 0.0
        if cfg.actuation_noise[0] or cfg.actuation_noise[1]:
            scale = np.maximum(np.abs(u[:, 0]) / lim.v_max, np.abs(u[:, 1]) / lim.omega_max)
            z = np.concatenate([r.normal(0.0, 1.0, (M, 2)) for r in noise_rngs])
            u += z * np.asarray(cfg.actuation_noise) * scale[:, None]
        heading = np.stack((np.cos(state[:, 2]), np.sin(state[:, 2])), -1)
        crowd.step(dt, state[:, :2], u[:, :1] * heading, robot.radius,
                   traj[:, k % cfg.replan_every:], dt)  # fmt: skip
        state = Unicycle.step(torch.as_tensor(state), torch.as_tensor(u), dt).numpy()
        t_now = (k + 1) * dt
        if H:
            d = np.linalg.norm(crowd.pos - state[:, None, :2], axis=-1)  # (B, H)
            h = d.argmin(1)
            dh = d[np.arange(B), h]
            closer = (dh < min_d) & moving
            closest[closer] = np.column_stack(
                (np.full(int(closer.sum()), t_now), crowd.pos[closer, h[closer]], h[closer])
            )
            min_d = np.where(moving, np.minimum(min_d, dh), min_d)
            contact |= moving & (dh < safety)
        near_goal = np.linalg.norm(state[:, :2] - goal[None, :2], axis=1) < cfg.goal_tolerance
        done_at[moving & near_goal] = t_now
        if (k + 1) % 5 == 0:
            path[:, (k + 1) // 5] = state[:, :2]
    path[:, 0] = view.robot[:2]
    remaining = np.linalg.norm(state[:, :2] - goal[None, :2], axis=1)
    ttg = np.where(np.isnan(done_at), cfg.duration + remaining / lim.v_max, done_at)
    delay = _people_delay(walkers, p0, crowd.pos, S, cfg.duration)
    outcomes = []
    for i, s in enumerate(strategies):
        r = slice(i * M, (i + 1) * M)
        tt = mean_ci(ttg[r])
        md = mean_ci(np.where(np.isfinite(min_d[r]), min_d[r], 99.0))
        cp = proportion_ci(int(contact[r].sum()), M)
        dl = mean_ci(delay[r])
        score = tt.mean + cfg.risk_weight * cp.mean + cfg.delay_weight * dl.mean
        o = StrategyOutcome(
            strategy=s, time_to_goal=tt, reached=float(np.mean(~np.isnan(done_at[r]))),
            spread=(float(np.percentile(ttg[r], 5)), float(np.percentile(ttg[r], 95))),
            min_distance=md, contact=cp, people_delay=dl, score=float(score),
            path=path[r].mean(0), times=ttg[r].copy(),
        )  # fmt: skip
        if H:
            who = closest[r, 3]
            who = who[np.isfinite(who)].astype(int)
            if len(who):
                h = int(np.bincount(who).argmax())
                sel = closest[r][closest[r, 3] == h]
                o.person = int(view.track_ids[h]) if h < len(view.track_ids) else h
                o.crossing = (float(sel[:, 0].mean()), float(sel[:, 1].mean()),
                              float(sel[:, 2].mean()))  # fmt: skip
        outcomes.append(o)
    outcomes.sort(key=lambda o: o.score)
    for rank, o in enumerate(outcomes, 1):
        o.rank = rank
    return WhatIfResult(view.t, cfg, outcomes, 1e3 * (time.perf_counter() - t0),
                        planner_config.risk.sigma)  # fmt: skip


def _stream(seed: int, name: str) -> int:
    """A strategy's random stream: from the what-if's seed and the strategy's name."""
    return (int(seed) * 1_000_003 + zlib.crc32(name.encode())) % (2**31)


def _start_velocities(walkers: list[list[Walker]]) -> np.ndarray:
    """(M, H, 2): each drawn person walking at their speed towards their target (standing
    people: at rest)."""
    out = np.zeros((len(walkers), len(walkers[0]) if walkers else 0, 2))
    for m, ws in enumerate(walkers):
        for h, w in enumerate(ws):
            d = w.waypoints[0] - w.start
            n = float(np.linalg.norm(d))
            if n > 0.05:
                out[m, h] = w.speed * d / n
    return out


def _people_delay(
    walkers: list[list[Walker]], p0: np.ndarray, p1: np.ndarray, S: int, duration: float
) -> np.ndarray:
    """(B,) person-seconds each rollout's people lost against walking on freely at their speed
    along their route (what they would have covered, less how far along it they got, over
    their speed; standing people lose nothing)."""
    M = len(walkers)
    B, H = p0.shape[:2]
    out = np.zeros(B)
    for b in range(B):
        for h in range(H):
            w = walkers[b % M][h]
            pts = np.vstack((p0[b, h][None], np.asarray(w.waypoints, dtype=np.float64)))
            seg = np.diff(pts, axis=0)
            lengths = np.linalg.norm(seg, axis=1)
            if lengths.sum() < 0.05:
                continue
            free = min(float(lengths.sum()), w.speed * duration)
            out[b] += max(0.0, free - _progress(pts, seg, lengths, p1[b, h])) / w.speed
    return out


def _progress(pts: np.ndarray, seg: np.ndarray, lengths: np.ndarray, p: np.ndarray) -> float:
    """How far along the polyline pts (W+1, 2) (segments seg, lengths) the point p (2,) is: its
    projection on the nearest segment, m from the start."""
    t = np.clip(((p - pts[:-1]) * seg).sum(1) / np.maximum(lengths**2, 1e-12), 0.0, 1.0)
    near = pts[:-1] + t[:, None] * seg
    k = int(np.linalg.norm(near - p, axis=1).argmin())
    return float(lengths[:k].sum() + t[k] * lengths[k])
