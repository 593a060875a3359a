"""Closed-loop episodes: a planner drives the robot while people move and are tracked.

The planner runs at its own rate (10 Hz); the world advances in `sim_dt` substeps with the
unicycle's exact motion, optional actuation noise on the applied (v, ω), and a crowd model:
any `Crowd`: `ScriptedPedestrians` (constant velocity, ignoring the robot: a scripted encounter for
planner tests; sim/scripted.py), `SocialForceCrowd` (reactive, optionally plan-aware;
sim/pedestrians.py) or `OrcaCrowd` (sim/orca.py). The predictor
observes people at the planner's rate with optional Gaussian position noise. Every trajectory is
kept.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
import torch

from xrdt.geometry import World, shortest_free_path
from xrdt.planning.protocol import Planner
from xrdt.prediction.base import Predictor
from xrdt.prediction.kalman import KalmanPredictor
from xrdt.robot import Unicycle
from xrdt.sim.crowds import Crowd
from xrdt.sim.metrics import Trajectories, episode_metrics
from xrdt.sim.scripted import ScriptedPedestrians
from xrdt.types import Prediction


@dataclass
class Snapshot:
    """What the planner saw and did at one instant, for figures."""

    time: float
    state: np.ndarray  # (3,)
    trajectory: np.ndarray  # (N+1, 3) nominal plan
    rollouts: np.ndarray  # (S, N+1, 3) sampled rollouts
    pred_mean: np.ndarray  # (H, N, 2)
    pred_cov: np.ndarray | None  # (H, N, 2, 2)


@dataclass
class PlanRecord:
    """The executed plan of one planner step and the prediction it was planned against, for
    judging the chance constraint afterwards (experiments/calibration.py)."""

    step: int  # planner step index: the plan starts at times[step]
    positions: np.ndarray  # (N, 2) planned robot positions at steps 1..N, m
    track_ids: list[int]  # prediction row h is person track_ids[h]
    mean: np.ndarray  # (H, N, 2) predicted positions, m
    cov: np.ndarray | None  # (H, N, 2, 2) predicted covariance, m²


@dataclass
class EpisodeResult:
    """Trajectories and outcome of one episode.

    times (T,), robot (T, 3) states, controls (T-1, 2), people (T, H, 2); outcome is "goal",
    "collision" or "timeout" (mutually exclusive).
    """

    times: np.ndarray
    robot: np.ndarray
    controls: np.ndarray
    people: np.ndarray
    outcome: str
    robot_radius: float
    human_radius: float
    goal: np.ndarray
    plan_ms: np.ndarray
    snapshots: list[Snapshot] = field(default_factory=list)
    world: World | None = None
    collision_with: str = ""  # what the robot hit: "wall" or "person:<index>" ("": nothing)
    plans: list[PlanRecord] = field(default_factory=list)  # with record_plans=True
    crowd_stats: dict[str, float] = field(default_factory=dict)  # the crowd's own counts
    _metrics: dict[str, float | str] | None = field(default=None, repr=False, compare=False)

    def trajectories(self, people_goals: np.ndarray | None = None) -> Trajectories:
        """The episode as metrics input (sim/metrics.py)."""
        return Trajectories(
            self.times,
            self.robot,
            self.people,
            self.robot_radius,
            self.human_radius,
            self.goal,
            self.outcome,
            people_goals,
        )

    def metrics(self, people_goals: np.ndarray | None = None) -> dict[str, float | str]:
        """All episode metrics (sim/metrics.py), plus the median planner step time. Computed once
        for the default (no people goals) and reused by the shorthand properties."""
        if people_goals is None and self._metrics is not None:
            return dict(self._metrics)
        shortest = None
        if self.world is not None and self.world.polygons:
            try:
                # To where the robot stopped (within the goal tolerance on success).
                shortest = shortest_free_path(
                    self.world, self.robot[0], self.robot[-1], self.robot_radius
                )
            except ValueError:
                shortest = None  # walled in: the straight line stands in
        m = episode_metrics(self.trajectories(people_goals), shortest_path=shortest)
        m["collision_with"] = self.collision_with
        m.update(self.crowd_stats)
        m["plan_ms_median"] = float(np.median(self.plan_ms)) if self.plan_ms.size else 0.0
        if people_goals is None:
            self._metrics = dict(m)
        return m

    # Shorthands for the most used metrics.
    @property
    def duration(self) -> float:
        """Robot duration: time until the goal (or the end of the episode), s."""
        return float(self.times[-1] - self.times[0])

    @property
    def mean_speed(self) -> float:
        """Robot mean speed: path length / duration, m/s."""
        return float(self.metrics()["robot_speed_mps"])

    @property
    def min_distance(self) -> float:
        """Minimum centre-to-centre robot–person distance, m (inf: no people)."""
        return float(self.metrics()["min_distance_m"])

    @property
    def min_clearance(self) -> float:
        """Minimum surface gap: centre distance − robot radius − human radius, m."""
        return float(self.metrics()["min_clearance_m"])

    def summary(self) -> dict[str, float | str]:
        """The headline metrics (a subset of `metrics()`)."""
        m = self.metrics()
        keys = (
            "outcome",
            "robot_duration_s",
            "robot_speed_mps",
            "min_distance_m",
            "min_clearance_m",
            "path_length_m",
            "plan_ms_median",
        )
        return {k: m[k] for k in keys}


def run_episode(
    planner: Planner,
    start: np.ndarray,
    goal: np.ndarray,
    pedestrians: Crowd | None = None,
    *,
    world: World | None = None,
    predictor: Predictor | None = None,
    max_time: float = 30.0,
    goal_tolerance: float = 0.3,
    snapshot_times: tuple[float, ...] = (),
    snapshot_rollouts: int = 48,
    history: float = 2.0,
    sim_dt: float | None = None,
    actuation_noise: tuple[float, float] = (0.0, 0.0),
    actuation_noise_model: Literal["velocity", "additive"] = "velocity",
    observation_noise: float = 0.0,
    seed: int = 0,
    sensors: Callable[[Any, np.ndarray], Mapping[int, Any]] | None = None,
    record_plans: bool = False,
) -> EpisodeResult:
    """Run the planner in closed loop until the goal, a collision or `max_time` (s).

    The predictor (default: the constant-velocity Kalman filter) observes the people at the
    planner's rate, starting `history` s before the robot moves (ATLAS's T_obs = 20 frames at
    10 Hz is 2 s; the filter gets the same; a reactive crowd walks that pre-roll with the robot
    standing still). The world advances in `sim_dt` substeps (default: the planner's dt); the
    applied control gets Gaussian noise per planner step: std `actuation_noise` (m/s, rad/s)
    scaled by how hard the robot is driven, max(|v|/v_max, |ω|/ω_max) (`actuation_noise_model`
    "velocity", the default), or that std whatever the command ("additive");
    observed positions get std `observation_noise` (m). `sensors(crowd, robot)`, when given,
    returns each person's headset frame with the robot's body (x, y, radius) in view (e.g.
    `EgocentricRig.observe`), passed to the predictor as
    `observe(t, positions, ego=...)` (ATLAS). A collision is a robot–person centre
    distance below the sum of radii, or the robot disc overlapping a static obstacle, checked at
    every world step; `collision_with` says which ("wall" or "person:<index>").
    `record_plans` keeps every step's executed plan and prediction (`EpisodeResult.plans`).
    """
    cfg = planner.config
    dt, N = cfg.dt, cfg.horizon
    sub = max(1, round(dt / sim_dt)) if sim_dt else 1
    h = dt / sub
    rng = np.random.default_rng(seed)
    start = np.asarray(start, dtype=np.float64)
    goal = np.asarray(goal, dtype=np.float64)
    crowd = (
        pedestrians
        if pedestrians is not None
        else ScriptedPedestrians(np.zeros((0, 2)), np.zeros((0, 2)))
    )
    predictor = predictor if predictor is not None else KalmanPredictor()
    world = world if world is not None else planner.world
    if actuation_noise_model not in ("velocity", "additive"):
        raise ValueError(
            f"actuation_noise_model must be 'velocity' or 'additive', got {actuation_noise_model!r}"
        )
    r_robot = planner.robot.radius
    limits = planner.robot.limits
    radii = crowd.radii if len(crowd.radii) else np.array([0.3])
    r_human = float(radii.max())
    planner.reset()
    state = start.copy()

    def observe(t: float) -> None:
        pos = crowd.pos
        noisy = pos + rng.normal(0.0, observation_noise, pos.shape) if observation_noise else pos
        positions = {j: noisy[j] for j in range(len(noisy))}
        if sensors is not None:
            robot = np.array([state[0], state[1], r_robot])
            ego = sensors(crowd, robot)
            for e in ego.values():  # the twin knows where its robot is (odometry)
                e.robot = np.array(state[:3], dtype=np.float64)
            predictor.observe(t, positions, ego=ego)
        else:
            predictor.observe(t, positions)

    if isinstance(crowd, ScriptedPedestrians):
        crowd.time = -history
    for i in range(-round(history / dt), 0):
        observe(i * dt)
        for _ in range(sub):
            crowd.step(h, robot_pos=state[:2], robot_vel=np.zeros(2), robot_radius=r_robot)
    times, states, controls, people, plan_ms = [0.0], [state.copy()], [], [crowd.pos.copy()], []
    snapshots: list[Snapshot] = []
    plans: list[PlanRecord] = []
    pending = sorted(snapshot_times)
    outcome = "timeout"
    collision_with = ""  # "wall" or "person:<index>" once the robot touches one
    walls = world is not None and bool(world.polygons)
    steps = round(max_time / dt)
    for i in range(steps):
        t = i * dt
        observe(t)
        pred: Prediction = predictor.predict(N, dt)
        plan = planner.step(state, goal, pred)
        plan_ms.append(plan.info["timings"]["total_ms"])
        traj = plan.trajectory.detach().cpu().numpy().astype(np.float64)
        if record_plans:
            plans.append(
                PlanRecord(
                    step=i,
                    positions=traj[1:, :2].copy(),
                    track_ids=list(predictor.track_ids()),
                    mean=np.asarray(pred.mean, dtype=np.float64)[..., :2],
                    cov=None if pred.cov is None else np.asarray(pred.cov, dtype=np.float64),
                )
            )
        if pending and t >= pending[0] - 1e-9:
            pending.pop(0)
            snapshots.append(
                Snapshot(
                    time=t,
                    state=state.copy(),
                    trajectory=traj,
                    rollouts=planner.sample_rollouts(state, snapshot_rollouts).cpu().numpy(),
                    pred_mean=np.asarray(pred.mean, dtype=np.float64),
                    pred_cov=None if pred.cov is None else np.asarray(pred.cov, dtype=np.float64),
                )
            )
        u = plan.control.detach().cpu().to(torch.float64).numpy()
        if actuation_noise[0] or actuation_noise[1]:
            # Wheel slip and motor error grow with the commanded motion, and a robot told to
            # stand still stands still (the velocity motion model of Thrun et al. 2005 has
            # variances that grow with v² and ω²; ours caps the scale at 1, so the configured std
            # stays the largest one, as `wall_margin` assumes). Additive noise turned a robot
            # that held for 25 s by about 1 rad.
            scale = 1.0
            if actuation_noise_model == "velocity":
                scale = max(abs(u[0]) / limits.v_max, abs(u[1]) / limits.omega_max)
            u = u + rng.normal(0.0, 1.0, 2) * np.asarray(actuation_noise) * scale
        u_t = torch.as_tensor(u)
        for _ in range(sub):
            v_world = u[0] * np.array([np.cos(state[2]), np.sin(state[2])])
            crowd.step(
                h,
                robot_pos=state[:2],
                robot_vel=v_world,
                robot_radius=r_robot,
                robot_plan=traj,
                plan_dt=dt,
            )
            state = Unicycle.step(torch.as_tensor(state), u_t, h).numpy()
            # Contacts are checked at every world step, not only at the planner's.
            ped = crowd.pos
            if len(ped) and not collision_with:
                hit = np.nonzero(np.linalg.norm(ped - state[:2], axis=1) < r_robot + crowd.radii)
                if hit[0].size:
                    collision_with = f"person:{int(hit[0][0])}"
            if world is not None and walls and not collision_with:
                if float(world.sdf(torch.as_tensor(state[None, :2]))[0]) < r_robot:
                    collision_with = "wall"
        t_next = (i + 1) * dt
        times.append(t_next)
        states.append(state.copy())
        controls.append(u)
        people.append(crowd.pos.copy())
        if collision_with:
            outcome = "collision"
            break
        if np.linalg.norm(state[:2] - goal[:2]) < goal_tolerance:
            outcome = "goal"
            break
    return EpisodeResult(
        times=np.asarray(times),
        robot=np.asarray(states),
        controls=np.asarray(controls).reshape(-1, 2),
        people=np.asarray(people).reshape(len(times), -1, 2),
        outcome=outcome,
        robot_radius=r_robot,
        human_radius=r_human,
        goal=goal,
        plan_ms=np.asarray(plan_ms),
        snapshots=snapshots,
        world=world,
        collision_with=collision_with,
        plans=plans,
        crowd_stats=dict(stats()) if callable(stats := getattr(crowd, "stats", None)) else {},
    )
