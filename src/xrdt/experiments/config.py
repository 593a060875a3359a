"""Experiment configuration, one flow for `xrdt demo` and `xrdt bench`: the closed loop's physics
and noise (`EpisodeConfig`), what both set up (`SetupConfig`: scenario, crowd model, predictor,
planner settings, physics), and the two experiments as files — a benchmark
(`xrdt bench --config FILE`, e.g. `configs/bench_table2.yaml`) and a demo
(`xrdt demo --config FILE`, e.g. `configs/demo.yaml`)."""

from __future__ import annotations

import importlib
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import AfterValidator, BaseModel, ConfigDict, Field

from xrdt.config_files import load_config
from xrdt.planning.protocol import Planner
from xrdt.sim.crowds import Crowd
from xrdt.sim.episode import EpisodeResult, run_episode
from xrdt.sim.scenario import Trial


class EpisodeConfig(BaseModel):
    """How a closed-loop episode is simulated (ours: the paper gives none of these)."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, validate_assignment=True)

    sim_dt: float = Field(0.02, gt=0, description="world step, s (the planner runs at its dt)")
    actuation_noise: tuple[float, float] = Field(
        (0.02, 0.05), description="std of the applied (v, ω), m/s and rad/s, per planner step"
    )
    actuation_noise_model: Literal["velocity", "additive"] = Field(
        "velocity",
        description="'velocity': the std scales with max(|v|/v_max, |ω|/ω_max), so a robot that "
        "holds does not move (ours, after Thrun et al. 2005); 'additive': the same std whatever "
        "the command",
    )
    observation_noise: float = Field(0.03, ge=0, description="std of observed positions, m")
    history: float = Field(2.0, ge=0, description="tracking before the robot moves, s")

    def run(
        self, planner: Planner, trial: Trial, crowd: Crowd, predictor: Any, seed: int, **extra: Any
    ) -> EpisodeResult:
        """One closed-loop episode of `trial` with these physics (`sim.episode.run_episode`;
        `extra`: its other keyword arguments, e.g. sensors or snapshot_times)."""
        return run_episode(
            planner,
            trial.start,
            trial.goal,
            crowd,
            world=trial.world,
            predictor=predictor,
            max_time=trial.spec.max_time,
            sim_dt=self.sim_dt,
            actuation_noise=self.actuation_noise,
            actuation_noise_model=self.actuation_noise_model,
            observation_noise=self.observation_noise,
            history=self.history,
            seed=seed,
            **extra,
        )


def _registered(path: str) -> AfterValidator:
    """A field validator: the value must be a name in the registry at `path` ("module:NAME"),
    imported when first used (the registries import the parts they name)."""

    def check(value: str) -> str:
        module, name = path.split(":")
        registry = getattr(importlib.import_module(module), name)
        return str(registry.check(value))

    return AfterValidator(check)


def _valid_planner(value: dict[str, Any]) -> dict[str, Any]:
    from xrdt.planning.config import MPPIConfig

    MPPIConfig.model_validate(value)  # errors name the field (planner.<field>)
    return value


# Names of registered parts, and MPPI planner settings, as validated config field types.
CrowdName = Annotated[str, _registered("xrdt.sim.crowds:CROWDS")]
RobotName = Annotated[str, _registered("xrdt.robot:ROBOTS")]
PredictorName = Annotated[str, _registered("xrdt.experiments.predictors:LIVE_PREDICTORS")]
MethodName = Annotated[str, _registered("xrdt.experiments.bench:BENCH_METHODS")]
PlannerName = Annotated[str, _registered("xrdt.planning:PLANNERS")]
PlannerSettings = Annotated[dict[str, Any], AfterValidator(_valid_planner)]


def merged(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    """`base` updated by `over`, nested mappings merged key by key."""
    out = dict(base)
    for k, v in over.items():
        out[k] = merged(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


class SetupConfig(BaseModel):
    """What a closed-loop experiment sets up: where, who, how they are predicted, how the MPPI
    planners are configured and how the world is simulated."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, validate_assignment=True)

    scenario: str = Field("corridor", description="shipped scenario name or a file path")
    human_model: CrowdName = Field("social_force", description="a name of sim.crowds.CROWDS")
    predictor: PredictorName = Field(
        "kf", description="HA-MPPI's predictor, a name of experiments.predictors.LIVE_PREDICTORS"
    )
    atlas_run: Path | None = Field(None, description="trained ATLAS run (predictor: atlas)")
    seed: int = Field(0, description="first seed")
    samples: int = Field(1024, ge=2, description="K of the MPPI planners (DRA-MPPI: 400)")
    robot: RobotName = Field("husky", description="robot preset, a name of robot.ROBOTS")
    planner: PlannerSettings = Field(
        default_factory=dict,
        description="MPPIConfig settings for every MPPI planner (e.g. cost_params, risk); a "
        "method's own settings (DRA-MPPI's K and density samples) and `samples` apply on top",
    )
    episode: EpisodeConfig = Field(default_factory=EpisodeConfig)

    def mppi_config(self, **method: Any) -> Any:
        """The MPPIConfig of one planner: `planner`, then `samples`, then the method's own."""
        from xrdt.planning.config import MPPIConfig

        return MPPIConfig.model_validate(
            merged(merged(self.planner, {"num_samples": self.samples}), method)
        )


class ExperimentConfig(SetupConfig):
    """A benchmark: scenario × pedestrian counts × methods × seeded trials."""

    peds: list[int] = Field(default_factory=lambda: [1, 2], min_length=1)
    trials: int = Field(30, ge=1)
    methods: list[str] = Field(default_factory=lambda: ["all"], min_length=1)


class DemoConfig(SetupConfig):
    """The demo: one planner, one pedestrian count, the figure's seed plus more seeds."""

    method: PlannerName = Field("ha-mppi", description="a name of planning.PLANNERS")
    peds: int = Field(2, ge=0)
    plan_aware: bool = Field(True, description="people see the robot's plan (w/ XR-DT)")
    seeds: int = Field(10, ge=1, description="seeds run (median and range reported)")
    animate: bool = Field(True, description="also write demo.gif")
    device: str = Field("cpu", description="torch device of the planner")


def load_experiment(path: str | Path) -> ExperimentConfig:
    return load_config(path, ExperimentConfig, what="experiment config")


def load_demo(path: str | Path) -> DemoConfig:
    return load_config(path, DemoConfig, what="demo config")
