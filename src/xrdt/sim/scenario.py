"""Scenario files: worlds, the robot's task and the people, with per-trial randomisation.

A scenario is a YAML (or TOML) file validated by `ScenarioSpec`; `sample(seed, peds)` draws one
concrete trial. Shipped scenarios live in `xrdt/scenarios/` and are loaded by name.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from xrdt.config_files import load_config
from xrdt.geometry import World
from xrdt.sim.pedestrians import Walker

SCENARIO_DIR = Path(__file__).resolve().parent.parent / "scenarios"
MAX_SPEED = 3.0  # m/s, the fastest a scenario's person may walk
ROBOT_RADIUS = 0.5  # m, the Husky's footprint (xrdt.robot.HUSKY)


class CorridorSpec(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)
    length: float = Field(gt=0)
    width: float = Field(gt=0)
    x0: float = 0.0
    wall_thickness: float = Field(0.2, gt=0)


class WorldSpec(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)
    corridor: CorridorSpec | None = None
    polygons: list[list[tuple[float, float]]] = Field(default_factory=list)
    doors: list[tuple[tuple[float, float], tuple[float, float]]] = Field(
        default_factory=list, description="closed doors on walls (visual only), as segments"
    )

    @field_validator("polygons")
    @classmethod
    def _polys(cls, v: list[list[tuple[float, float]]]) -> list[list[tuple[float, float]]]:
        for i, poly in enumerate(v):
            if len(poly) < 3:
                raise ValueError(f"polygon {i} needs at least 3 vertices, got {len(poly)}")
        return v

    def build(self) -> World:
        extra = [np.asarray(p, dtype=float) for p in self.polygons]
        doors = [np.asarray(d, dtype=float) for d in self.doors]
        if self.corridor is not None:
            c = self.corridor
            w = World.corridor(c.length, c.width, c.wall_thickness, c.x0, obstacles=extra)
            w.doors = doors
            return w
        return World(polygons=extra, doors=doors)


class RobotSpec(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)
    start: tuple[float, float, float]
    goal: tuple[float, float]


class PedestrianSpec(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)
    start: tuple[float, float]
    goals: list[tuple[float, float]] = Field(min_length=1)
    speed: float = Field(1.3, gt=0, le=MAX_SPEED)
    start_time: float = Field(0.0, ge=0)
    radius: float = Field(0.3, gt=0)
    stop_time: float | None = Field(None, ge=0)
    stop_duration: float = Field(0.0, ge=0)


class Randomisation(BaseModel):
    """Uniform ± ranges applied per trial."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)
    ped_start: tuple[float, float] = (0.0, 0.0)
    ped_speed: float = Field(0.0, ge=0)
    ped_start_time: float = Field(0.0, ge=0)
    robot_start_y: float = Field(0.0, ge=0)


class ScenarioSpec(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)
    name: str
    description: str = ""
    world: WorldSpec
    robot: RobotSpec
    pedestrians: list[PedestrianSpec] = Field(default_factory=list)
    randomise: Randomisation = Field(default_factory=Randomisation)
    max_time: float = Field(40.0, gt=0)

    @model_validator(mode="after")
    def _speed_ranges(self) -> ScenarioSpec:
        """Every randomised speed must stay in PedestrianSpec's range (0, 3] m/s."""
        dv = self.randomise.ped_speed
        for i, p in enumerate(self.pedestrians):
            if p.speed - dv <= 0 or p.speed + dv > MAX_SPEED:
                raise ValueError(
                    f"pedestrians.{i}.speed {p.speed:g} ± randomise.ped_speed {dv:g} m/s leaves "
                    f"the allowed range (0, {MAX_SPEED:g}] m/s"
                )
        return self

    def sample(
        self,
        seed: int,
        peds: int | None = None,
        plan_aware: bool = False,
        robot_radius: float = ROBOT_RADIUS,
    ) -> Trial:
        """One trial: the first `peds` people of the file (all when None), randomised by seed.

        Raises ValueError naming the field and the trial seed when the drawn trial is impossible
        (the robot, its goal or a person inside or touching an obstacle, a person's straight leg
        between goals through an obstacle, a person's goal under the robot at its start, people
        overlapping the robot or each other at the start)."""
        if peds is not None and not 0 <= peds <= len(self.pedestrians):
            raise ValueError(
                f"scenario {self.name!r} defines {len(self.pedestrians)} pedestrians, "
                f"asked for {peds}"
            )
        rng = np.random.default_rng(seed)
        rz = self.randomise
        walkers = []
        for ps in self.pedestrians[: peds if peds is not None else len(self.pedestrians)]:
            start = np.array(ps.start) + rng.uniform(-1, 1, 2) * np.array(rz.ped_start)
            walkers.append(
                Walker(
                    start=start,
                    waypoints=np.array(ps.goals, dtype=float),
                    speed=float(ps.speed + rng.uniform(-1, 1) * rz.ped_speed),
                    radius=ps.radius,
                    start_time=float(
                        max(0.0, ps.start_time + rng.uniform(-1, 1) * rz.ped_start_time)
                    ),
                    stop_time=ps.stop_time,
                    stop_duration=ps.stop_duration,
                    plan_aware=plan_aware,
                )
            )
        start = np.array(self.robot.start, dtype=float)
        start[1] += rng.uniform(-1, 1) * rz.robot_start_y
        trial = Trial(self, self.world.build(), start, np.array(self.robot.goal), walkers, seed)
        check_trial(trial, robot_radius)
        return trial


def _xy(p: np.ndarray) -> str:
    return "(" + ", ".join(f"{float(v):.2f}" for v in np.asarray(p).ravel()) + ")"


def check_trial(trial: Trial, robot_radius: float = 0.5) -> None:
    """Raise ValueError naming the field and the trial seed if the trial cannot be run as
    intended (see `ScenarioSpec.sample`)."""
    import torch

    where = f"scenario {trial.spec.name!r}, trial seed {trial.seed}"
    world = trial.world

    def clearance(p: np.ndarray) -> float:
        if not world.polygons:
            return float("inf")
        return float(world.sdf(torch.as_tensor(np.asarray(p, dtype=float)[:2])))

    for w in trial.walkers:
        if not (0 < w.speed <= MAX_SPEED):  # the load-time check makes this unreachable
            raise ValueError(f"{where}: a pedestrian speed of {w.speed:.2f} m/s was drawn")
    c = clearance(trial.start)
    if c < robot_radius:
        raise ValueError(
            f"{where}: robot.start {_xy(trial.start)} is {c:.2f} m from an "
            f"obstacle, less than the robot radius {robot_radius:g} m (inside a wall?)"
        )
    c = clearance(trial.goal)
    if c < robot_radius:
        raise ValueError(
            f"{where}: robot.goal {_xy(trial.goal)} is {c:.2f} m from an "
            f"obstacle, less than the robot radius {robot_radius:g} m: it cannot be reached"
        )
    for i, w in enumerate(trial.walkers):
        c = clearance(w.start)
        if c < w.radius:
            raise ValueError(
                f"{where}: pedestrians.{i}.start {_xy(w.start)} is {c:.2f} m "
                f"from an obstacle, less than its radius {w.radius:g} m"
            )
        for k, g in enumerate(w.waypoints):
            if clearance(g) < 0:
                raise ValueError(
                    f"{where}: pedestrians.{i}.goals.{k} {_xy(g)} is inside an obstacle"
                )
        # The crowd models steer straight at each goal and only slide along walls: a leg that
        # crosses an obstacle strands the person against it (the room's table did, and the
        # robot waited for a person who could never pass).
        legs = np.vstack((w.start[None], w.waypoints))
        for k in range(len(legs) - 1):
            a, b = legs[k], legs[k + 1]
            n = max(2, int(np.ceil(np.linalg.norm(b - a) / 0.05)) + 1)
            pts = a + np.linspace(0.0, 1.0, n)[:, None] * (b - a)
            if world.polygons and float(world.sdf(torch.as_tensor(pts)).min()) < 0:
                frm = "start" if k == 0 else f"goals.{k - 1}"
                raise ValueError(
                    f"{where}: pedestrians.{i}: the straight leg from {frm} {_xy(a)} to "
                    f"goals.{k} {_xy(b)} crosses an obstacle; add a goal that goes round it"
                )
        # A goal the robot covers where it starts can only be reached once the robot has left:
        # the room's entrance had two, and the person waited for the robot while the robot,
        # holding for the person, waited for them (11 s, then a detour round the table).
        for k, g in enumerate(w.waypoints):
            gap = float(np.linalg.norm(g - trial.start[:2])) - w.radius - robot_radius
            if gap < 0:
                raise ValueError(
                    f"{where}: pedestrians.{i}.goals.{k} {_xy(g)} lies under the robot at "
                    f"its start {_xy(trial.start[:2])} ({-gap:.2f} m of overlap): the person "
                    "could only reach it once the robot has left"
                )
        gap = float(np.linalg.norm(w.start - trial.start[:2])) - w.radius - robot_radius
        if w.start_time == 0 and gap < 0:
            raise ValueError(
                f"{where}: pedestrians.{i}.start {_xy(w.start)} overlaps the "
                f"robot at the start ({-gap:.2f} m of overlap)"
            )
        for j in range(i):
            o = trial.walkers[j]
            gap = float(np.linalg.norm(w.start - o.start)) - w.radius - o.radius
            if gap < 0 and w.start_time == o.start_time:
                raise ValueError(
                    f"{where}: pedestrians.{j} and pedestrians.{i} overlap at the start "
                    f"({-gap:.2f} m)"
                )


class Trial:
    """A concrete, seeded instance of a scenario."""

    def __init__(
        self,
        spec: ScenarioSpec,
        world: World,
        start: np.ndarray,
        goal: np.ndarray,
        walkers: list[Walker],
        seed: int,
    ) -> None:
        self.spec, self.world, self.start, self.goal = spec, world, start, goal
        self.walkers, self.seed = walkers, seed


def load_scenario(name_or_path: str | Path) -> ScenarioSpec:
    """Load a shipped scenario by name (e.g. "corridor") or any YAML/TOML file by path.

    A malformed file raises ValueError naming the offending field."""
    path = Path(name_or_path)
    if not path.suffix:
        path = SCENARIO_DIR / f"{name_or_path}.yaml"
        if not path.exists():
            raise ValueError(
                f"unknown scenario {name_or_path!r}; shipped: {', '.join(list_scenarios())}"
            )
    return load_config(path, ScenarioSpec, what="scenario file")


def list_scenarios() -> list[str]:
    """Names of the shipped scenarios."""
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.yaml"))
