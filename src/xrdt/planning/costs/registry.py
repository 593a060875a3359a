"""The cost terms `MPPIConfig.costs` can name: one line per term."""

from __future__ import annotations

from collections.abc import Callable, Sequence

from xrdt.geometry import SDFGrid
from xrdt.planning.config import CostWeights
from xrdt.planning.costs.base import CostContext, CostTerm
from xrdt.planning.costs.control import ControlCost
from xrdt.planning.costs.goal import GoalCost
from xrdt.planning.costs.obstacle import StaticObstacleCost
from xrdt.planning.costs.pedestrian import PedestrianProximityCost
from xrdt.planning.costs.preference import PreferenceCost
from xrdt.registry import Registry


def _obstacle(c: CostContext) -> CostTerm | None:
    if c.sdf is None:
        return None  # no static world: the term has nothing to score
    w = c.weights
    return StaticObstacleCost(c.sdf, c.robot_radius, w.obstacle, w.obstacle_margin, w.collision)


# The terms `MPPIConfig.costs` can name, in their default order; a new term is one module with
# its CostTerm subclass plus one line here (the chance constraint is added by the planner).
COST_TERMS: Registry[Callable[[CostContext], CostTerm | None]] = Registry("cost term")
COST_TERMS.register(
    "goal",
    lambda c: GoalCost(c.weights.goal, c.weights.goal_terminal, c.weights.goal_yaw_terminal),
    "distance to the goal per step and at the end, terminal yaw",
)
COST_TERMS.register(
    "control",
    lambda c: ControlCost(c.weights.effort_v, c.weights.effort_omega, c.weights.smoothness),
    "effort and smoothness",
)
COST_TERMS.register(
    "preference",
    lambda c: PreferenceCost(c.weights.speed, c.weights.preferred_speed, c.weights.heading),
    "preferred speed and heading to the goal",
)
COST_TERMS.register(
    "pedestrian",
    lambda c: PedestrianProximityCost(
        c.safety_radius, c.weights.pedestrian, c.weights.pedestrian_margin, c.weights.collision
    ),
    "clearance to people's predicted means",
)
COST_TERMS.register("obstacle", _obstacle, "clearance to walls and obstacles")


def default_cost_terms(
    weights: CostWeights,
    *,
    sdf: SDFGrid | None,
    robot_radius: float,
    safety_radius: float,
    names: Sequence[str] | None = None,
) -> list[CostTerm]:
    """The named cost terms (default: all of COST_TERMS, in order); the chance constraint is
    added per planner."""
    ctx = CostContext(weights, sdf, robot_radius, safety_radius)
    terms = [COST_TERMS.get(n)(ctx) for n in (COST_TERMS.names() if names is None else names)]
    return [t for t in terms if t is not None]
