"""Chance-constraint risk evaluators: collision probability of robot rollouts with predicted people.

The collision event at rollout k, step t, person o is ‖p_t^k − x_t^o‖ < r with the person's
position x_t^o ~ N(p̂_t^o, Σ_t^o) and r the sum of the robot and human radii. Every evaluator returns
per-(rollout, step, person) probabilities P_coll (K, N, H); the paper's chance constraint
P_safety = 1 − P_coll ≥ 1 − σ is violated when P_coll > σ.

* `MonteCarloRisk` — the paper's estimator (Algorithm 1): N_mc residual samples e ~ N(0, Σ_t^o)
  per person and step, shared by all rollouts; rollouts farther than r + max‖e‖ (or nearer than
  r − max‖e‖) are decided without touching the samples, which changes no result.
* `AnalyticRisk` — no sampling noise. Isotropic Σ = s²I: P_coll = F_ncχ²(r²/s²; 2, d²/s²) exactly,
  tabulated once on a normalised grid, and the decision P_coll > σ is exactly d < d*(s, r, σ) from a
  table of critical distances. Anisotropic Σ: a one-dimensional Gauss–Legendre quadrature along the
  minor axis with the major axis integrated in closed form (see `gaussian_disc_probability`); for
  decisions alone (HA-MPPI), a table of where P_coll > σ (`critical_region.py`: the region is convex
  and cut once along each ray, so one boundary per direction), with the quadrature inside the
  table's measured error band, so the decisions are the quadrature's at a fraction of its cost.
* `DensityMCRisk` — DRA-MPPI's estimator (Trevisan, Mustafa et al. 2025): N_mc points drawn
  uniformly once per step in the box around all rollouts, the predicted density integrated over the
  robot disc by Monte Carlo, and the joint probability 1 − Π_o(1 − P_o) over people.

Each evaluator is one module (`monte_carlo`, `analytic` with its `critical_region`, `density`)
implementing `base.RiskEvaluator`, registered by name in `registry.py` (a new evaluator: one
module plus one line there); `reference.py` holds the slow references the tests and benchmarks
compare with.
"""

from xrdt.planning.risk.analytic import (
    AnalyticRisk,
    gaussian_disc_probability,
    isotropic_collision_probability,
)
from xrdt.planning.risk.base import RiskEvaluator, RiskResult, _cov_factor
from xrdt.planning.risk.density import DensityMCRisk
from xrdt.planning.risk.monte_carlo import MonteCarloRisk
from xrdt.planning.risk.reference import disc_probability_reference, monte_carlo_reference
from xrdt.planning.risk.registry import RISK_EVALUATORS, make_risk_evaluator

__all__ = [
    "RISK_EVALUATORS",
    "AnalyticRisk",
    "DensityMCRisk",
    "MonteCarloRisk",
    "RiskEvaluator",
    "RiskResult",
    "_cov_factor",
    "disc_probability_reference",
    "gaussian_disc_probability",
    "isotropic_collision_probability",
    "make_risk_evaluator",
    "monte_carlo_reference",
]
