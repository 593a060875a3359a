"""Candidate robot strategies for the what-if service (VR-DT) and the decision (MR-DT).

A strategy is a planner configuration (overrides of the hub's `MPPIConfig`) and a behaviour that
sets the planner's goal each step (`GoalPolicy`):

* ``go``: the robot's own goal (with the overrides, e.g. the lane term's side);
* ``yield``: while someone ahead walks towards the robot within `yield_range`, the goal is a
  waiting pose at the side of the way (the kept-to side's wall, `yield_gap` from it), facing along
  the way; once they have passed, the robot's goal again;
* ``follow``: while someone ahead walks the robot's way (towards its goal) within
  `follow_range`, the goal is `follow_gap` behind them, so the robot keeps their pace instead of
  overtaking; nobody to follow: the robot's goal.

The shipped four are `DEFAULT_STRATEGIES`; a file (`load_strategies`: YAML, TOML or JSON with a
`strategies:` list) adds any others, each checked like a hub configuration.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from xrdt.geometry import World
from xrdt.planning.config import MPPIConfig

Behaviour = Literal["go", "yield", "follow"]


class Strategy(BaseModel):
    """One candidate: a name, a behaviour and planner overrides."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    name: str = Field(pattern=r"^[A-Za-z0-9_\-]{1,40}$", description="shown to people; unique")
    description: str = ""
    behaviour: Behaviour = "go"
    planner: dict[str, Any] = Field(
        default_factory=dict,
        description="overrides of the hub's planner configuration (MPPIConfig fields; nested "
        "tables merge, e.g. {cost_params: {lane: {side: left}}})",
    )
    yield_range: float = Field(6.0, gt=0, description="yield to people this close ahead, m")
    yield_gap: float = Field(0.1, ge=0, description="clearance to the wall while waiting, m")
    follow_range: float = Field(8.0, gt=0, description="follow people this close ahead, m")
    follow_gap: float = Field(1.5, gt=0, description="distance kept behind them, m")

    def planner_config(self, base: MPPIConfig) -> MPPIConfig:
        """The base configuration with this strategy's overrides (ValueError naming a bad one)."""
        if not self.planner:
            return base
        merged = _merge(base.model_dump(), self.planner)
        try:
            return MPPIConfig.model_validate(merged)
        except ValueError as exc:
            raise ValueError(f"strategy {self.name!r}: bad planner override: {exc}") from None

    @property
    def side(self) -> float:
        """+1 when the robot keeps right (the lane term's default), −1 when it keeps left."""
        lane = self.planner.get("cost_params", {}).get("lane", {})
        return -1.0 if lane.get("side") == "left" else 1.0


def _merge(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for k, v in over.items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


DEFAULT_STRATEGIES: tuple[Strategy, ...] = (
    Strategy(
        name="pass_right",
        description="keep to the right and pass (the corridor convention)",
        planner={"cost_params": {"lane": {"side": "right"}}},
    ),
    Strategy(
        name="pass_left",
        description="keep to the left and pass",
        planner={"cost_params": {"lane": {"side": "left"}}},
    ),
    Strategy(
        name="yield",
        description="wait at the right-hand wall until the people coming have passed",
        behaviour="yield",
    ),
    Strategy(
        name="follow",
        description="walk behind someone going the robot's way instead of overtaking",
        behaviour="follow",
    ),
)


class StrategyFile(BaseModel):
    model_config = ConfigDict(extra="forbid")
    strategies: list[Strategy] = Field(min_length=1)
    replace_defaults: bool = Field(
        False, description="only the file's strategies (default: the shipped four, then these)"
    )


def load_strategies(path: str | Path | None) -> list[Strategy]:
    """The shipped strategies and those of a file (None: the shipped ones); a name used twice
    is an error."""
    if path is None:
        return list(DEFAULT_STRATEGIES)
    from xrdt.config_files import load_config

    spec = load_config(path, StrategyFile, what="strategy file")
    out = ([] if spec.replace_defaults else list(DEFAULT_STRATEGIES)) + spec.strategies
    names = [s.name for s in out]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise ValueError(f"{path}: strategy names must be unique, {dup} appear twice")
    base = MPPIConfig()
    for s in out:
        s.planner_config(base)  # every override is checked now, not when first chosen
    return out


def by_name(strategies: list[Strategy], name: str) -> Strategy:
    for s in strategies:
        if s.name == name:
            return s
    raise ValueError(f"unknown strategy {name!r}; known: {', '.join(s.name for s in strategies)}")


class GoalPolicy:
    """The goal a strategy gives the planner each step, for B robots at once (the what-if's
    rollouts; the live tick is B = 1). Holds each robot's waiting pose while it yields."""

    def __init__(
        self, strategy: Strategy, B: int, world: World | None, robot_radius: float
    ) -> None:
        self.s, self.B, self.world, self.radius = strategy, B, world, robot_radius
        self.pose: list[np.ndarray | None] = [None] * B
        self.person = np.full(B, -1)  # whom each robot yields to or follows (-1: nobody)
        self.local = np.zeros(B, dtype=bool)  # the last goals that are the strategy's targets

    def goals(
        self, robot: np.ndarray, goal: np.ndarray, pos: np.ndarray, vel: np.ndarray
    ) -> np.ndarray:
        """(B, 3) goals (NaN yaw: none) for robots (B, ≥2) going to goal (2,) or (3,), with
        people at pos (B, H, 2) walking at vel (B, H, 2)."""
        g = np.full((self.B, 3), np.nan)
        g[:, : len(goal)] = goal
        self.local = np.zeros(self.B, dtype=bool)
        if self.s.behaviour == "go" or pos.shape[1] == 0:
            return g
        way = goal[None, :2] - robot[:, :2]
        way /= np.maximum(np.linalg.norm(way, axis=1, keepdims=True), 1e-9)  # (B, 2)
        rel = pos - robot[:, None, :2]  # (B, H, 2)
        ahead = (rel * way[:, None]).sum(-1)
        along = (vel * way[:, None]).sum(-1)  # + walking the robot's way
        dist = np.linalg.norm(rel, axis=-1)
        if self.s.behaviour == "yield":
            coming = (ahead > 0) & (along < -0.2) & (dist < self.s.yield_range)
            for b in range(self.B):
                if not coming[b].any():
                    self.pose[b], self.person[b] = None, -1
                    continue
                if self.pose[b] is None:
                    self.pose[b] = self._side_pose(robot[b, :2], way[b])
                self.person[b] = int(np.where(coming[b], dist[b], np.inf).argmin())
                g[b], self.local[b] = self.pose[b], True
            return g
        # follow
        going = (ahead > 0) & (along > 0.3) & (dist < self.s.follow_range)
        for b in range(self.B):
            if not going[b].any():
                self.person[b] = -1
                continue
            h = int(np.where(going[b], dist[b], np.inf).argmin())
            self.person[b] = h
            v = vel[b, h] / max(float(np.linalg.norm(vel[b, h])), 1e-9)
            target = pos[b, h] - self.s.follow_gap * v
            if float((target - robot[b, :2]) @ way[b]) <= 0:  # too close already: stay
                target = robot[b, :2]
            g[b, :2], g[b, 2] = target, math.atan2(v[1], v[0])
            self.local[b] = True
        return g

    def _side_pose(self, here: np.ndarray, way: np.ndarray) -> np.ndarray:
        """Where to wait: from `here` towards the kept-to side as far as the wall allows
        (`yield_gap` clearance), facing along the way."""
        side = self.s.side * np.array([way[1], -way[0]])
        reach = 0.0
        if self.world is not None and self.world.polygons:
            ts = np.linspace(0.0, 2.5, 51)
            sdf = self.world.sdf(here[None] + ts[:, None] * side[None]).numpy()
            free = sdf >= self.radius + self.s.yield_gap
            # The largest free offset reached without crossing an obstacle.
            blocked = np.nonzero(~free)[0]
            reach = float(ts[blocked[0] - 1]) if len(blocked) and blocked[0] > 0 else 0.0
            if not len(blocked):
                reach = float(ts[-1])
        p = here + reach * side
        return np.array([p[0], p[1], math.atan2(way[1], way[0])])
