"""Experiment configuration: the closed loop's physics and noise (shared by `xrdt demo` and
`xrdt bench`) and a whole benchmark as a file (`xrdt bench --config FILE`, e.g.
`configs/bench_table2.yaml`)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from pydantic import BaseModel, ConfigDict, Field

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
            observation_noise=self.observation_noise,
            history=self.history,
            seed=seed,
            **extra,
        )


class ExperimentConfig(BaseModel):
    """A benchmark: scenario × pedestrian counts × methods × seeded trials."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, validate_assignment=True)

    scenario: str = Field("corridor", description="shipped scenario name or a file path")
    peds: list[int] = Field(default_factory=lambda: [1, 2], min_length=1)
    trials: int = Field(30, ge=1)
    methods: list[str] = Field(default_factory=lambda: ["all"], min_length=1)
    human_model: str = Field("social_force", description="a name of sim.crowds.CROWDS")
    predictor: str = Field("kf", description="HA-MPPI's predictor: kf or atlas")
    atlas_run: Path | None = None
    seed: int = Field(0, description="first trial seed")
    samples: int = Field(1024, ge=2, description="K of the MPPI planners (DRA-MPPI: 400)")
    episode: EpisodeConfig = Field(default_factory=EpisodeConfig)


def load_experiment(path: str | Path) -> ExperimentConfig:
    return load_config(path, ExperimentConfig, what="experiment config")
