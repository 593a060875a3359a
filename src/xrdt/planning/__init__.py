"""Motion planning: the MPPI core, cost terms, chance-constraint risk evaluators and planners."""

from xrdt.planning.config import MPPIConfig, RiskConfig
from xrdt.planning.mppi import MPPIPlanner, SavitzkyGolay, importance_weights
from xrdt.planning.planners import DRAMPPI, HAMPPI, PLANNERS, VanillaMPPI
from xrdt.planning.risk import (
    AnalyticRisk,
    DensityMCRisk,
    MonteCarloRisk,
    RiskEvaluator,
    RiskResult,
)

__all__ = [
    "DRAMPPI",
    "HAMPPI",
    "PLANNERS",
    "AnalyticRisk",
    "DensityMCRisk",
    "MPPIConfig",
    "MPPIPlanner",
    "MonteCarloRisk",
    "RiskConfig",
    "RiskEvaluator",
    "RiskResult",
    "SavitzkyGolay",
    "VanillaMPPI",
    "importance_weights",
]
