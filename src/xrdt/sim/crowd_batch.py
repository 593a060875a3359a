"""B crowds, one per world of a batch, stepped at once (the what-if service's rollouts,
`twin/whatif.py`).

The social-force models take every world's people as one crowd whose people interact only within
their own world (`SocialForceCrowd.groups`) and react to their own world's robot, so a step is one
set of vectorised NumPy operations over B·H people rather than B of them. Other crowd models
(ORCA through pyrvo) are stepped one world after the other, which is correct but B times slower.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from xrdt.geometry import World
from xrdt.sim.crowds import CROWDS, Crowd
from xrdt.sim.negotiation import NegotiationParams
from xrdt.sim.pedestrians import SocialForceCrowd, Walker

# The crowd models whose worlds step as one crowd, and whether they negotiate.
_JOINT = {"social_force": False, "social_force_negotiating": True}


class CrowdBatch:
    """B worlds' people, H in each: walkers[b] are world b's (every world the same count).

    pos and vel are (B, H, 2) m and m/s; `step` takes each world's robot as (B, 2) arrays and
    its broadcast plan as (B, M, 2|3)."""

    def __init__(self, walkers: Sequence[Sequence[Walker]], world: World, model: str) -> None:
        CROWDS.check(model)
        counts = {len(w) for w in walkers}
        if len(counts) != 1:
            raise ValueError(f"every world of a crowd batch needs the same people, got {counts}")
        self.B, self.H = len(walkers), counts.pop()
        self.model = model
        self.joint: SocialForceCrowd | None = None
        self.crowds: list[Crowd] = []
        if model in _JOINT:
            flat = [w for ws in walkers for w in ws]
            groups = np.repeat(np.arange(self.B), self.H)
            negotiation = NegotiationParams() if _JOINT[model] else None
            self.joint = SocialForceCrowd(flat, world, negotiation=negotiation, groups=groups)
        else:
            self.crowds = [CROWDS.get(model)(list(ws), world) for ws in walkers]

    @property
    def pos(self) -> np.ndarray:
        if self.joint is not None:
            return self.joint.pos.reshape(self.B, self.H, 2)
        return np.stack([np.asarray(c.pos).reshape(self.H, 2) for c in self.crowds])

    @property
    def vel(self) -> np.ndarray:
        if self.joint is not None:
            return self.joint.vel.reshape(self.B, self.H, 2)
        return np.stack([np.asarray(c.vel).reshape(self.H, 2) for c in self.crowds])

    @property
    def time(self) -> float:
        return self.joint.time if self.joint is not None else self.crowds[0].time

    def set_state(self, pos: np.ndarray, vel: np.ndarray) -> None:
        """Place every world's people: pos, vel (B, H, 2) (joint models only)."""
        if self.joint is None:
            raise ValueError(f"the {self.model!r} crowd model cannot be placed after it starts")
        self.joint.pos = np.asarray(pos, dtype=np.float64).reshape(self.B * self.H, 2).copy()
        self.joint.vel = np.asarray(vel, dtype=np.float64).reshape(self.B * self.H, 2).copy()

    def step(
        self,
        dt: float,
        robot_pos: np.ndarray,
        robot_vel: np.ndarray,
        robot_radius: float = 0.5,
        robot_plan: np.ndarray | None = None,
        plan_dt: float = 0.1,
    ) -> None:
        """Advance every world by dt (s): robot_pos, robot_vel (B, 2); robot_plan (B, M, 2|3)."""
        rp = np.asarray(robot_pos, dtype=np.float64).reshape(self.B, -1)[:, :2]
        rv = np.asarray(robot_vel, dtype=np.float64).reshape(self.B, 2)
        if self.joint is not None:
            per = np.repeat(np.arange(self.B), self.H)  # each person's world
            plan = None if robot_plan is None else np.asarray(robot_plan)[per]
            self.joint.step(dt, rp[per], rv[per], robot_radius, plan, plan_dt)
            return
        for b, crowd in enumerate(self.crowds):
            plan = None if robot_plan is None else np.asarray(robot_plan)[b]
            crowd.step(dt, rp[b], rv[b], robot_radius, plan, plan_dt)
