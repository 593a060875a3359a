"""The crowd models a scenario's people can follow, by name (`xrdt bench --human-model`).

Each factory takes the trial's walkers and world and returns a crowd with the interface the
closed loop drives (`sim/episode.py`): `step`, positions and velocities of everyone."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

from xrdt.geometry import World
from xrdt.registry import Registry
from xrdt.sim.pedestrians import Walker


def _social_force(walkers: Sequence[Walker], world: World) -> Any:
    from xrdt.sim.pedestrians import SocialForceCrowd

    return SocialForceCrowd(list(walkers), world)


def _orca(walkers: Sequence[Walker], world: World) -> Any:
    from xrdt.sim.orca import OrcaCrowd

    return OrcaCrowd(list(walkers), world)


CROWDS: Registry[Callable[[Sequence[Walker], World], Any]] = Registry("human model")
CROWDS.register("social_force", _social_force, "social force + time-to-collision, reactive")
CROWDS.register("orca", _orca, "ORCA through pyrvo")
