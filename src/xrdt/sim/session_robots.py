"""Robots that drive among the walkers of a synthetic session (`xrdt synth --robot-share`), by
name (`SessionRobotConfig.policies`): one class per policy and a registry line.

* `ha-mppi`: the paper's planner with the constant-velocity Kalman filter and its measured
  Σ_h(t) (`xrdt bench --predictor kf`), so the sessions hold the robot the model will share the
  corridor with.
* `scripted`: the shortest free path to the goal at a cruise speed drawn per walk, keeping to
  the right of the straight line by an offset drawn per walk (0 to as far as the walls allow),
  a turn rate held within the robot's limits, a stop while someone is close ahead (its yield
  distance is drawn per walk) and stop-and-go pauses: a robot that does not plan round people,
  so the walkers' reactions are not only to one planner's habits.

Each robot is a unicycle (`xrdt.robot.Unicycle`); `act(t, crowd)` is called at the headset rate
and returns the command (v m/s, ω rad/s) held until the next call and the plan the robot
broadcasts ((N+1, 3), spaced `plan_dt`, or None) for the plan-aware walkers. At its goal a robot
stops and stays, an obstacle the walkers pass.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Protocol

import numpy as np
import torch

from xrdt.geometry import GeodesicField, World
from xrdt.registry import Registry
from xrdt.robot import HUSKY, Unicycle
from xrdt.sim.crowds import Bodies

GOAL_TOLERANCE = 0.3  # m, as in the closed-loop episodes


class SessionRobot(Protocol):
    """A robot of a synthetic session: its state (x, y, yaw), body radius (m) and policy."""

    state: np.ndarray
    radius: float
    plan_dt: float

    def act(self, t: float, crowd: Bodies) -> tuple[np.ndarray, np.ndarray | None]: ...


class ScriptedRobot:
    """Shortest free path to the goal at `cruise` m/s, `keep_right` m right of the straight line
    where the goal is in sight (see the module docstring); stops while a person is within
    `yield_distance` m in a ±60° cone ahead, and pauses 1–3 s at `pause_rate` pauses per
    second."""

    plan_dt = 0.1

    def __init__(
        self,
        world: World,
        start: np.ndarray,
        goal: np.ndarray,
        rng: np.random.Generator,
        radius: float = HUSKY.radius,
    ) -> None:
        self.state = np.asarray(start, dtype=np.float64).copy()
        self.goal = np.asarray(goal, dtype=np.float64)[:2]
        self.radius = radius
        self.rng = rng
        self.cruise = float(rng.uniform(0.4, HUSKY.v_max))
        self.yield_distance = float(rng.uniform(0.8, 2.0))
        self.pause_rate = 0.05
        self._pause_until = -math.inf
        self.field = (
            GeodesicField(world, self.goal, radius + 0.05, host_only=True)
            if world.polygons
            else None
        )
        # The lane: the start-goal line moved right by an offset drawn, then shrunk until the
        # robot keeps 0.15 m from the walls half-way.
        d = self.goal - self.state[:2]
        self._along = d / max(float(np.linalg.norm(d)), 1e-9)
        self._right = np.array([self._along[1], -self._along[0]])
        self.keep_right = float(rng.uniform(0.0, 0.8))
        mid = self.state[:2] + 0.5 * d
        while self.keep_right > 0 and (
            float(world.sdf(mid + self.keep_right * self._right)) < radius + 0.15
        ):
            self.keep_right = max(0.0, self.keep_right - 0.05)

    def _heading(self) -> np.ndarray:
        """Unit vector to drive along: towards the lane 2 m ahead, or the goal in its last 2 m;
        the shortest free path where the goal is out of sight."""
        p = self.state[:2]
        if self.field is not None and not bool(self.field.in_sight_at(p[None])[0]):
            return self.field.direction_at(p[None])[0]
        d = self.goal - p
        if float(d @ self._along) > 2.0:
            end = self.goal + self.keep_right * self._right
            foot = end + float((p - end) @ self._along) * self._along
            d = foot + 2.0 * self._along - p
        return d / max(float(np.linalg.norm(d)), 1e-9)

    def act(self, t: float, crowd: Bodies) -> tuple[np.ndarray, np.ndarray | None]:
        p, yaw = self.state[:2], float(self.state[2])
        if np.linalg.norm(self.goal - p) < GOAL_TOLERANCE:
            return np.zeros(2), None
        if t >= self._pause_until and self.rng.random() < self.pause_rate * self.plan_dt:
            self._pause_until = t + float(self.rng.uniform(1.0, 3.0))
        e = self._heading()
        err = math.atan2(e[1], e[0]) - yaw
        err = math.atan2(math.sin(err), math.cos(err))
        omega = float(np.clip(2.0 * err, -HUSKY.omega_max, HUSKY.omega_max))
        v = self.cruise * max(0.0, math.cos(err))  # turn on the spot when facing away
        rel = np.asarray(crowd.pos, dtype=np.float64) - p
        if len(rel):
            norm = np.linalg.norm(rel, axis=1)
            gap = norm - np.asarray(crowd.radii) - self.radius
            ahead = rel @ np.array([math.cos(yaw), math.sin(yaw)]) > 0.5 * norm
            if np.any(ahead & (gap < self.yield_distance)):
                v = 0.0
        if t < self._pause_until:
            v = 0.0
        u = np.array([v, omega])
        return u, self._rollout(u)

    def _rollout(self, u: np.ndarray, steps: int = 30) -> np.ndarray:
        """The command held for `steps` plan steps: what the robot would broadcast. The
        unicycle's step is exact for a held command, so step k is one step of k·u."""
        k = torch.arange(steps + 1, dtype=torch.float64)[:, None]
        x = torch.as_tensor(self.state).expand(steps + 1, 3)
        return Unicycle.step(x, k * torch.as_tensor(u), self.plan_dt).numpy()


class PlannerRobot:
    """HA-MPPI (`num_samples` rollouts) with the Kalman filter and Σ_h(t) measured on the
    scenario's walks, replanning at every call."""

    def __init__(
        self,
        world: World,
        start: np.ndarray,
        goal: np.ndarray,
        rng: np.random.Generator,
        scenario: str = "corridor",
        num_samples: int = 256,
    ) -> None:
        from xrdt.planning import HAMPPI, MPPIConfig
        from xrdt.prediction import KalmanPredictor
        from xrdt.prediction.residuals import CalibratedPredictor
        from xrdt.sim.walks import kalman_residual_covariance

        self.planner = HAMPPI(
            MPPIConfig(num_samples=num_samples), world=world, seed=int(rng.integers(1 << 31))
        )
        self.predictor = CalibratedPredictor(
            KalmanPredictor(), kalman_residual_covariance(scenario)
        )
        self.state = np.asarray(start, dtype=np.float64).copy()
        self.goal = np.asarray(goal, dtype=np.float64)
        self.radius = self.planner.robot.radius
        self.plan_dt = self.planner.config.dt

    def act(self, t: float, crowd: Bodies) -> tuple[np.ndarray, np.ndarray | None]:
        pos = np.asarray(crowd.pos, dtype=np.float64)
        self.predictor.observe(t, {j: pos[j] for j in range(len(pos))})
        if np.linalg.norm(self.goal[:2] - self.state[:2]) < GOAL_TOLERANCE:
            return np.zeros(2), None
        cfg = self.planner.config
        plan = self.planner.step(self.state, self.goal, self.predictor.predict(cfg.horizon, cfg.dt))
        u = plan.control.detach().cpu().double().numpy()
        return u, plan.trajectory.detach().cpu().double().numpy()


RobotFactory = Callable[[World, np.ndarray, np.ndarray, np.random.Generator, str], SessionRobot]


def _scripted(
    world: World, start: np.ndarray, goal: np.ndarray, rng: np.random.Generator, scenario: str
) -> SessionRobot:
    return ScriptedRobot(world, start, goal, rng)


def _ha_mppi(
    world: World, start: np.ndarray, goal: np.ndarray, rng: np.random.Generator, scenario: str
) -> SessionRobot:
    return PlannerRobot(world, start, goal, rng, scenario)


SESSION_ROBOTS: Registry[RobotFactory] = Registry("session robot")
SESSION_ROBOTS.register("ha-mppi", _ha_mppi, "HA-MPPI with the Kalman filter and its Σ_h(t)")
SESSION_ROBOTS.register("scripted", _scripted, "shortest free path, keeps right, yields, pauses")
