"""The planner protocol: what the closed loop, the benchmark and the twin need of a planner.

MPPIPlanner (Vanilla MPPI, HA-MPPI, DRA-MPPI) and SHMPC implement it."""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import torch

from xrdt.geometry import World
from xrdt.robot import Unicycle
from xrdt.types import Plan, Prediction


@runtime_checkable
class Planner(Protocol):
    """config: has `dt` (s) and `horizon` (steps) of the predictions `step` wants; robot: its
    dynamics and footprint; world: the static world it plans in (None: free space)."""

    config: Any
    robot: Unicycle
    world: World | None

    def step(self, state: Any, goal: Any, prediction: Prediction | None = None) -> Plan:
        """One control cycle: state (3,), goal (2,) or (3,), predictions over the horizon."""
        ...

    def reset(self) -> None:
        """Forget the previous plan (a new episode)."""
        ...

    def sample_rollouts(self, state: Any, count: int = 64) -> torch.Tensor:
        """(count, N+1, 3) sampled rollouts around the nominal plan, for figures."""
        ...
