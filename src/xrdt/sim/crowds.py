"""The crowd protocol and the crowd models a scenario's people can follow, by name
(`xrdt bench --human-model`). Each factory takes the trial's walkers and world."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol, runtime_checkable

import numpy as np

from xrdt.catalog import CROWDS as _CROWDS
from xrdt.geometry import World
from xrdt.sim.pedestrians import Walker


@runtime_checkable
class Bodies(Protocol):
    """People as discs: pos (H, 2) m, vel (H, 2) m/s, radii (H,) m."""

    @property
    def pos(self) -> np.ndarray: ...

    @property
    def vel(self) -> np.ndarray: ...

    @property
    def radii(self) -> np.ndarray: ...


@runtime_checkable
class Crowd(Bodies, Protocol):
    """People the closed loop (`sim/episode.py`) moves: their bodies, the crowd's clock `time`
    (s), and `step`, which advances it by dt (s) given the robot's position, velocity, radius and
    broadcast plan ((M, 2|3), spaced plan_dt) for the people who react to it or see its plan.
    SocialForceCrowd, OrcaCrowd and ScriptedPedestrians implement it."""

    time: float

    def step(
        self,
        dt: float,
        robot_pos: np.ndarray | None = None,
        robot_vel: np.ndarray | None = None,
        robot_radius: float = 0.5,
        robot_plan: np.ndarray | None = None,
        plan_dt: float = 0.1,
    ) -> None: ...


def social_force(walkers: Sequence[Walker], world: World) -> Crowd:
    from xrdt.sim.pedestrians import SocialForceCrowd

    return SocialForceCrowd(list(walkers), world)


def orca(walkers: Sequence[Walker], world: World) -> Crowd:
    from xrdt.sim.orca import OrcaCrowd

    return OrcaCrowd(list(walkers), world)


def social_force_negotiating(walkers: Sequence[Walker], world: World) -> Crowd:
    from xrdt.sim.negotiation import NegotiationParams
    from xrdt.sim.pedestrians import SocialForceCrowd

    return SocialForceCrowd(list(walkers), world, negotiation=NegotiationParams())


def orca_negotiating(walkers: Sequence[Walker], world: World) -> Crowd:
    from xrdt.sim.negotiation import NegotiationParams
    from xrdt.sim.orca import OrcaCrowd

    return OrcaCrowd(list(walkers), world, negotiation=NegotiationParams())


#: The crowd models by name: `xrdt.catalog.CROWDS` (its lines name the factories above).
CROWDS = _CROWDS
