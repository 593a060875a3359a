"""What every cost term shares: the rollout batch it scores, the term interface, what it is built
from, and the sum over terms with its per-term breakdown."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import Any, ClassVar

import torch
from pydantic import BaseModel, ConfigDict

from xrdt.geometry import SDFGrid, World
from xrdt.planning.risk import RiskResult


@dataclass
class RolloutBatch:
    """What cost terms see.

    states:   (K, T+1, 3) states; index 0 is the state before the first control.
    controls: (K, T, 2) applied controls (after limits).
    previous: (2,) or (K, 2) control applied just before controls[:, 0].
    goal:     (3,) goal [x, y, yaw]; yaw is NaN when the goal has none.
    ped_mean: (H, T, 2) predicted positions at the T steps, ped_cov: (H, T, 2, 2) or None.
    waiting:  the goal is a waiting pose in front of a passage (planning/passages.py), not the
              robot's own goal.
    """

    states: torch.Tensor
    controls: torch.Tensor
    previous: torch.Tensor
    goal: torch.Tensor
    ped_mean: torch.Tensor
    ped_cov: torch.Tensor | None
    dt: float
    has_goal_yaw: bool = False
    waiting: bool = False

    @property
    def positions(self) -> torch.Tensor:
        """(K, T, 2) positions after each control."""
        return self.states[:, 1:, :2]

    # Quantities several terms need are computed once per batch.
    @cached_property
    def to_goal(self) -> torch.Tensor:
        """(K, T, 2) vector from each position to the goal."""
        return self.goal[:2] - self.positions

    @cached_property
    def goal_distance(self) -> torch.Tensor:
        """(K, T) distance to the goal, m."""
        v = self.to_goal
        return torch.sqrt(v[..., 0] * v[..., 0] + v[..., 1] * v[..., 1])

    @cached_property
    def heading(self) -> tuple[torch.Tensor, torch.Tensor]:
        """(cos, sin) of the yaw at every state, each (K, T+1): several terms need them."""
        yaw = self.states[..., 2]
        return torch.cos(yaw), torch.sin(yaw)

    @cached_property
    def ped_distance(self) -> torch.Tensor:
        """(K, T, H) centre distance to each person's predicted mean, m."""
        pos = self.positions
        # Contiguous (1, T, H): a transposed view would make every (K, T, H) result, and each
        # op that mixes them with (K, T, ...) tensors, strided.
        mx = self.ped_mean[..., 0].transpose(0, 1).contiguous()[None]
        my = self.ped_mean[..., 1].transpose(0, 1).contiguous()[None]
        dx = pos[..., 0:1] - mx
        dy = pos[..., 1:2] - my
        return torch.sqrt(dx * dx + dy * dy)


@dataclass
class TermCost:
    """What one term costs a batch: stage (K, T) and terminal (K,) parts (None: none), for the
    chance constraint the risk evaluation behind its stage cost, and for a hard constraint the
    (K,) samples that break it."""

    stage: torch.Tensor | None
    terminal: torch.Tensor | None
    risk: RiskResult | None = None
    infeasible: torch.Tensor | None = None


class TermParams(BaseModel):
    """Base of a term's parameters: strict (unknown keys, NaN and inf are errors) and validated
    on assignment."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, validate_assignment=True)


class CostTerm:
    """A weighted cost term, registered by `name`, in the style of Nav2's MPPI critics: the
    term declares its parameters (`Params`, a `TermParams` model that `MPPIConfig.cost_params`
    holds under the term's name) and is built from them and the planner's context. Subclasses
    implement `stage` and/or `terminal`; `evaluate` returns both (and anything else a term
    measures)."""

    name: str = "term"
    Params: ClassVar[type[TermParams]] = TermParams

    @classmethod
    def build(cls, params: Any, ctx: CostContext) -> CostTerm | None:
        """The term for these parameters in this context (None: nothing to score, e.g. no
        static world for the obstacle term)."""
        return cls(params, ctx)  # type: ignore[call-arg]

    def stage(self, batch: RolloutBatch) -> torch.Tensor | None:
        return None

    def terminal(self, batch: RolloutBatch) -> torch.Tensor | None:
        return None

    def evaluate(self, batch: RolloutBatch) -> TermCost:
        return TermCost(self.stage(batch), self.terminal(batch))


@dataclass(frozen=True)
class CostContext:
    """What a cost term is built from besides its parameters: the static world's SDF (None: no
    obstacles), the robot's radius and the robot + human collision radius (m), the robot's top
    speed (m/s), the planner's step (s), the robot's acceleration limit (m/s², None: none), the
    static world itself (None: none) and the speed at or below which the robot is at rest for
    the terms about people (m/s; None: they count every step; `risk.passive_safety`)."""

    sdf: SDFGrid | None
    robot_radius: float
    safety_radius: float
    v_max: float = 1.0
    dt: float = 0.1
    accel_max: float | None = 3.0
    world: World | None = None
    rest_speed: float | None = None


@dataclass
class CostBreakdown:
    """Costs of a batch: total (K,), per term name (K,) (stage summed over steps + terminal),
    the chance constraint's risk evaluation and stage cost (K, T) when it ran, and the (K,)
    samples that break a hard constraint (None: no term has one)."""

    total: torch.Tensor
    terms: dict[str, torch.Tensor]
    risk: RiskResult | None = None
    chance_stage: torch.Tensor | None = None
    infeasible: torch.Tensor | None = None


def total_cost(terms: list[CostTerm], batch: RolloutBatch) -> CostBreakdown:
    """Every term's cost of the batch and their sum."""
    K = batch.states.shape[0]
    total = torch.zeros(K, dtype=batch.states.dtype, device=batch.states.device)
    per: dict[str, torch.Tensor] = {}
    out = CostBreakdown(total, per)
    for term in terms:
        c = term.evaluate(batch)
        part: torch.Tensor | None = None
        if c.stage is not None:
            part = c.stage.sum(-1)
        if c.terminal is not None:
            part = c.terminal if part is None else part + c.terminal
        if part is not None:
            per[term.name] = per[term.name] + part if term.name in per else part
            total = total + part
        if c.risk is not None:
            out.risk, out.chance_stage = c.risk, c.stage
        if c.infeasible is not None:
            out.infeasible = (
                c.infeasible if out.infeasible is None else out.infeasible | c.infeasible
            )
    out.total = total
    return out
