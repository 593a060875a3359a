"""The planners, as configurations of the one MPPI core (mppi.py).

* `VanillaMPPI` (Williams et al. 2017): people enter only through their mean prediction
  (proximity cost and contact penalty); no chance constraint.
* `HAMPPI` (the paper's Algorithm 1): the same core plus the per-person, per-step chance constraint
  P_safety ≥ 1 − σ as a hard penalty, with the predictor's Σ_h(t); the evaluator is chosen by
  `config.risk.evaluator` (default "analytic").
* `DRAMPPI` (Trevisan, Mustafa et al. 2025): DRA-MPPI's spatial Monte Carlo estimate of the joint
  collision probability, with cost ω_soft·P̂ + ω_hard·1[P̂ > σ].

Each takes `(config=None, *, world=None, robot=None, seed=None, device="cpu")`.
"""

from __future__ import annotations

from xrdt.catalog import PLANNERS  # the registry's lines (lazy: names known without torch)
from xrdt.planning.mppi import MPPIPlanner


class VanillaMPPI(MPPIPlanner):
    """MPPI with mean predictions only."""

    method = "vanilla"
    default_chance = None


class HAMPPI(MPPIPlanner):
    """Human-aware MPPI: chance-constrained MPPI with the paper's hard penalty."""

    method = "ha-mppi"
    default_chance = "hard"


class DRAMPPI(MPPIPlanner):
    """Dynamic risk-aware MPPI with its spatial Monte Carlo joint collision probability."""

    method = "dra-mppi"
    default_chance = "soft+hard"
    default_evaluator = "density"


__all__ = ["DRAMPPI", "HAMPPI", "PLANNERS", "VanillaMPPI"]
