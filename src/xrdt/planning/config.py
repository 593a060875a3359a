"""Planner configuration (pydantic), loadable from TOML or YAML.

Defaults are the paper's values where it gives one and this project's documented choices where it
does not (shared/PAPER.md, "HA-MPPI"): K = 1024, N = 40, dt = 0.1 s, λ = 1, Σ_u = diag(0.3², 0.6²),
σ = 0.05, N_mc = 1000, Savitzky–Golay window 9 / order 2 (the Nav2 MPPI controller's choice).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import (
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    field_validator,
    model_validator,
)

from xrdt.planning.passages import PassageParams


def _cost_params(v: Any) -> dict[str, Any]:
    from xrdt.planning.costs.registry import term_params

    return term_params(v)


# Term name → that term's parameters (its own pydantic model, `CostTerm.Params`), every
# registered term present: given values update the defaults, and a new term's parameters need no
# edit here (Nav2's MPPI controller reads each critic's parameters from its own namespace).
CostParams = Annotated[dict[str, Any], BeforeValidator(_cost_params)]


class RiskConfig(BaseModel):
    """Chance-constraint settings (used by HA-MPPI and DRA-MPPI, ignored by Vanilla MPPI)."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, validate_assignment=True)

    evaluator: str = Field(
        "analytic",
        description="HA-MPPI's estimator, a name of planning.risk.RISK_EVALUATORS ('analytic', "
        "'mc', 'density'); 'analytic' is exact and matches a 1e6-sample Monte Carlo on >= 99% of "
        "decisions (benchmarks/planner.py reports the agreement)",
    )
    sigma: float = Field(0.05, gt=0, lt=1, description="risk level σ (ours: 0.05)")

    @field_validator("evaluator")
    @classmethod
    def _known_evaluator(cls, v: str) -> str:
        from xrdt.planning.risk import RISK_EVALUATORS

        return RISK_EVALUATORS.check(v)

    mc_samples: int = Field(
        1000, ge=1, le=1_000_000, description="N_mc residual samples for 'mc' (ours: 1000)"
    )
    density_samples: int = Field(
        20_000, ge=1, description="N_mc points per step for 'density' (DRA-MPPI's value)"
    )
    penalty: float = Field(
        1000.0, ge=0, description="J_penalty added per (step, person) where P_safety < 1 − σ"
    )
    constraint_horizon: float | None = Field(
        None,
        gt=0,
        description="enforce the chance constraint over the first this-many seconds of the "
        "horizon only; None: the whole horizon, as Algorithm 1 is written (ours)",
    )
    fallback_horizon: float = Field(
        1.5,
        gt=0,
        description="when every sample violates the constraint, rank samples by their violations "
        "within this many seconds (ours; see MPPIPlanner._safest)",
    )
    passive_safety: bool = Field(
        True,
        description="count a step as a violation of the chance constraint, and charge the "
        "pedestrian cost, only while the robot moves (applied speed > rest_speed): holding "
        "still at the side is always admissible, and the robot does not flee from a person it "
        "can wait for. It assumes people avoid a robot at rest (both crowd models do); "
        "against people who never yield set it false (ours; see ChanceConstraintCost, README)",
    )
    passive_retreat: bool = Field(
        True,
        description="with passive_safety, a moving step does not violate the chance constraint "
        "for a person the robot is already too close to where it stands, while it moves away "
        "from them; holding does, once their predicted position is inside the collision "
        "distance (ours; HA-MPPI's hard mode only, see ChanceConstraintCost._leaving)",
    )
    rest_speed: float = Field(
        0.05, ge=0, description="speed, m/s, at or below which the robot counts as at rest"
    )
    soft_weight: float = Field(
        100.0, ge=0, description="DRA-MPPI ω_soft: cost per unit joint collision probability"
    )
    hard_weight: float = Field(
        1000.0, ge=0, description="DRA-MPPI ω_hard: cost per step with joint probability > σ"
    )


class MPPIConfig(BaseModel):
    """Configuration of the MPPI core and the planners built on it."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, validate_assignment=True)

    num_samples: int = Field(1024, ge=2, le=1_000_000, description="K, sampled control sequences")
    horizon: int = Field(40, ge=1, le=2000, description="N, steps (ours: 40)")
    dt: float = Field(0.1, gt=0, description="step length, s")
    temperature: float = Field(1.0, gt=0, description="λ of the importance weights")
    noise_std: tuple[float, float] = Field(
        (0.3, 0.6), description="standard deviations of δu = (δv, δω): Σ_u = diag(std²)"
    )
    iterations: int = Field(1, ge=1, le=100, description="MPPI updates per control step")
    arc_samples: int = Field(
        18,
        ge=0,
        description="extra samples replaced by constant-curvature arcs (v in {v_max/2, v_max} × "
        "evenly spaced yaw rates): i.i.d. per-step noise averages out over the horizon, so "
        "without them MPPI rarely explores a detour around an obstacle ahead (ours)",
    )
    max_arc_turn: float = Field(
        math.pi,
        gt=0,
        description="largest total turn of an arc sample over the horizon, rad: the arcs' yaw "
        "rates are capped at this / (N dt), so no arc is a closed loop (ours)",
    )
    turn_samples: int = Field(
        8,
        ge=0,
        description="extra samples that turn on the spot at full yaw rate by an angle evenly "
        "spaced over ±(π/4 … π) and then drive straight at v_max, for a robot that can turn in "
        "place: neither i.i.d. noise nor the arcs turn a unicycle that faces away from its way "
        "round, and it held there (ours; Nav2's rotation shim turns on the spot for the same "
        "reason)",
    )
    hold_samples: int = Field(
        6,
        ge=0,
        description="extra samples that follow the nominal sequence for k steps and then stop "
        "and hold (v = ω = 0), k evenly spaced over the horizon (k = 0 is the stop sample, always "
        "present): waiting for people is then a sampled choice rather than the average of noisy "
        "motions (ours)",
    )
    steer_offsets: tuple[float, ...] = Field(
        (0.05, 0.1, 0.2, 0.4),
        description="extra samples that keep the nominal sequence's speeds and shift its yaw "
        "rate by ±c·v/v_max for each c here, rad/s (a constant change of the path's curvature, "
        "none once the robot stands): when the chance constraint pins the speed profile, every "
        "noisy sample, which also changes the speeds, is unsafe, and a robot stopping for a "
        "person in a 2 m corridor could not straighten up: it stood 0.24 m from the wall instead "
        "of the lane's 0.1 m, and the person squeezed past it at the collision distance (ours). "
        "None on the way to a waiting pose (planning/passages.py), where the pose fixes the "
        "path's end and bent creeping paths turned the robot by up to 2.2 rad",
    )
    guide_samples: int = Field(
        2,
        ge=0,
        description="extra samples that follow the shortest free path to the goal (the geodesic "
        "field's descent) with a heading controller, at v_max, v_max/2, … (`planning/guide.py`; "
        "only while an obstacle hides the goal): no other family bends round a corner, and the "
        "robot went round a table's far side, the one an arc clears (ours)",
    )
    guide_delays: tuple[Annotated[float, Field(ge=0)], ...] = Field(
        (1.0, 2.0),
        description="the guide samples again after holding still for each of these times, s "
        "(≥ 0): waiting for someone to cross the short way and then taking it is one sample (ours)",
    )
    sg_window: int = Field(9, ge=0, description="Savitzky–Golay window (odd; 0 disables)")
    sg_order: int = Field(2, ge=0, description="Savitzky–Golay polynomial order")
    u_init: tuple[float, float] = Field((0.0, 0.0), description="control appended after the shift")

    @field_validator("u_init")
    @classmethod
    def _u_init_bounded(cls, v: tuple[float, float]) -> tuple[float, float]:
        # The robot's limits clamp it anyway; 1e308 once gave a NaN control.
        if any(not abs(x) <= 100 for x in v):
            raise ValueError(f"u_init must be [v, ω] within ±100 (m/s, rad/s), got {v}")
        return v

    robot_radius: float = Field(0.5, gt=0, description="robot footprint radius, m (Husky)")
    human_radius: float = Field(0.3, gt=0, description="human body radius, m")
    sdf_resolution: float = Field(0.02, gt=0, description="grid resolution of the static SDF, m")
    costs: list[str] = Field(
        default_factory=lambda: ["goal", "control", "preference", "pedestrian", "obstacle", "lane"],
        min_length=1,
        description="cost terms by name (planning.costs.COST_TERMS), summed in this order; the "
        "chance constraint is added by HA-MPPI and DRA-MPPI",
    )
    cost_params: CostParams = Field(
        default_factory=lambda: _cost_params(None),
        description="each cost term's parameters under its name (e.g. goal: {weight: 1.0}); "
        "unspecified ones keep their defaults",
    )
    risk: RiskConfig = Field(default_factory=RiskConfig)
    passages: PassageParams = Field(
        default_factory=PassageParams,
        description="waiting in front of doorways and other narrow passages (planning/passages.py)",
    )
    dtype: Literal["float32", "float64"] = "float32"

    @field_validator("costs")
    @classmethod
    def _known_costs(cls, v: list[str]) -> list[str]:
        from xrdt.planning.costs.registry import COST_TERMS

        return [COST_TERMS.check(n) for n in v]

    @field_validator("steer_offsets")
    @classmethod
    def _steer_positive(cls, v: tuple[float, ...]) -> tuple[float, ...]:
        if any(not 0 < c <= 100 for c in v) or len(v) > 64:
            raise ValueError(
                f"steer_offsets must be at most 64 positive yaw rates up to 100 rad/s, got {v}"
            )
        return v

    @field_validator("noise_std")
    @classmethod
    def _positive_noise(cls, v: tuple[float, float]) -> tuple[float, float]:
        if any(s <= 0 for s in v):
            raise ValueError(f"noise_std entries must be positive, got {v}")
        return v

    @model_validator(mode="after")
    def _check_sg(self) -> MPPIConfig:
        if self.sg_window:
            if self.sg_window % 2 == 0:
                raise ValueError(f"sg_window must be odd, got {self.sg_window}")
            if self.sg_order >= self.sg_window:
                raise ValueError(
                    f"sg_order ({self.sg_order}) must be below sg_window ({self.sg_window})"
                )
        return self

    @property
    def safety_radius(self) -> float:
        """r = robot radius + human radius (m)."""
        return self.robot_radius + self.human_radius

    @classmethod
    def from_file(cls, path: str | Path) -> MPPIConfig:
        """Load from a .toml, .yaml, .yml or .json file (a `planner:` table inside it, when
        present); unknown keys and bad values are errors naming the field."""
        from xrdt.config_files import load_config

        return load_config(path, cls, what="planner config", section="planner")
