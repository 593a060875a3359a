"""The evaluators `RiskConfig.evaluator` can name: one line per evaluator."""

from __future__ import annotations

from collections.abc import Callable

import torch

from xrdt.planning.risk.analytic import AnalyticRisk
from xrdt.planning.risk.base import RiskEvaluator
from xrdt.planning.risk.density import DensityMCRisk
from xrdt.planning.risk.monte_carlo import MonteCarloRisk
from xrdt.registry import Registry

# Each factory takes (mc_samples, density_samples, generator) and uses what it needs.
RISK_EVALUATORS: Registry[Callable[[int, int, torch.Generator | None], RiskEvaluator]] = Registry(
    "risk evaluator"
)
RISK_EVALUATORS.register(
    "analytic", lambda mc, dens, gen: AnalyticRisk(), "exact, no sampling noise (default)"
)
RISK_EVALUATORS.register(
    "mc", lambda mc, dens, gen: MonteCarloRisk(mc, generator=gen), "the paper's N_mc residuals"
)
RISK_EVALUATORS.register(
    "density",
    lambda mc, dens, gen: DensityMCRisk(dens, generator=gen),
    "DRA-MPPI's spatial Monte Carlo",
)


def make_risk_evaluator(
    name: str,
    *,
    mc_samples: int = 1000,
    density_samples: int = 20_000,
    generator: torch.Generator | None = None,
) -> RiskEvaluator:
    """Evaluator by name (`RISK_EVALUATORS`: "analytic", "mc" or "density")."""
    return RISK_EVALUATORS.get(name)(mc_samples, density_samples, generator)
