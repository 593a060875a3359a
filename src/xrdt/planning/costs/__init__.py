"""Cost terms of the MPPI objective, one per module, as composable weighted functions of a
rollout batch (`registry.py` names them for `MPPIConfig.costs`).

Each term returns a stage cost (K, T) for the T steps in the batch and/or a terminal cost (K,).
Stage costs are evaluated at the states reached after each control, so a batch with T = 1 (one
step, as pytorch_mppi calls its running cost) gives the same numbers as that step of a full batch.
"""

from xrdt.planning.costs.base import (
    CostBreakdown,
    CostContext,
    CostTerm,
    RolloutBatch,
    TermCost,
    TermParams,
    total_cost,
)
from xrdt.planning.costs.chance import ChanceConstraintCost
from xrdt.planning.costs.control import ControlCost
from xrdt.planning.costs.goal import GoalCost
from xrdt.planning.costs.obstacle import StaticObstacleCost
from xrdt.planning.costs.pedestrian import PedestrianProximityCost
from xrdt.planning.costs.preference import PreferenceCost
from xrdt.planning.costs.registry import COST_TERMS, default_cost_terms, term_params

__all__ = [
    "COST_TERMS",
    "ChanceConstraintCost",
    "ControlCost",
    "CostBreakdown",
    "CostContext",
    "CostTerm",
    "GoalCost",
    "PedestrianProximityCost",
    "PreferenceCost",
    "RolloutBatch",
    "StaticObstacleCost",
    "TermCost",
    "TermParams",
    "default_cost_terms",
    "term_params",
    "total_cost",
]
