"""Planner API, input validation, limits, determinism and fallbacks."""

import math
import re
from pathlib import Path

import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from xrdt.experiments.encounters import oncoming_encounter
from xrdt.geometry import World
from xrdt.planning import DRAMPPI, HAMPPI, MPPIConfig, VanillaMPPI
from xrdt.robot import HUSKY
from xrdt.types import Prediction

SMALL = MPPIConfig(num_samples=64, horizon=20)


def _pred(H: int = 1, N: int = 20) -> Prediction:
    t = np.arange(1, N + 1) * 0.1
    mean = np.stack([np.stack([3 - 1.0 * t, 0.5 + 0 * t], -1)] * H)
    cov = np.broadcast_to((0.05 + 0.1 * t)[None, :, None, None] ** 2 * np.eye(2), (H, N, 2, 2))
    return Prediction(mean=mean, cov=cov.copy())


@pytest.mark.parametrize("cls", [VanillaMPPI, HAMPPI, DRAMPPI])
def test_stable_api_shapes(cls):
    planner = cls(MPPIConfig(num_samples=64, horizon=40, dt=0.1), seed=0)
    pred = Prediction(
        mean=np.zeros((2, 40, 2)) + np.array([[[5.0, 1.0]], [[6.0, -1.0]]]),
        cov=np.tile(np.eye(2) * 0.01, (2, 40, 1, 1)),
    )
    plan = planner.step(np.zeros(3), np.array([10.0, 0.0]), pred)
    assert plan.control.shape == (2,)
    assert plan.trajectory.shape == (41, 3)
    assert plan.controls.shape == (40, 2)
    assert torch.allclose(plan.control, plan.controls[0])
    assert {"min_cost", "timings"} <= set(plan.info)
    assert "total_ms" in plan.info["timings"]
    # Inputs may also be torch tensors; goals may carry a yaw.
    plan = planner.step(torch.zeros(3), torch.tensor([10.0, 0.0, 0.0]), pred)
    assert torch.isfinite(plan.control).all()


def test_ha_mppi_reports_risk_per_pedestrian():
    enc = oncoming_encounter(2)
    plan = HAMPPI(MPPIConfig(num_samples=128), world=enc.world, seed=0).step(
        enc.state, enc.goal, enc.prediction
    )
    assert len(plan.info["risk"]) == 2
    assert all(0.0 <= r <= 1.0 for r in plan.info["risk"])


@pytest.mark.parametrize(
    "state,goal,match",
    [
        ([0.0, float("nan"), 0.0], [5.0, 0.0], "state contains NaN"),
        ([0.0, 0.0], [5.0, 0.0], r"state must have shape \(3,\)"),
        ([0.0, 0.0, 0.0], [5.0, float("inf")], "goal contains NaN or inf"),
        ([0.0, 0.0, 0.0], [5.0, 0.0, 1.0, 2.0], r"goal must have shape \(2,\) or \(3,\)"),
        ("abc", [5.0, 0.0], "state must be a numeric array"),
    ],
)
def test_bad_state_or_goal_is_a_clear_error(state, goal, match):
    with pytest.raises(ValueError, match=match):
        HAMPPI(SMALL, seed=0).step(state, goal)


def test_bad_predictions_are_clear_errors():
    p = HAMPPI(SMALL, seed=0)
    s, g = np.zeros(3), np.array([5.0, 0.0])
    with pytest.raises(ValueError, match=r"prediction\.mean must have shape"):
        p.step(s, g, Prediction(mean=np.zeros((20, 2))))
    with pytest.raises(ValueError, match="covers 10 steps but the planner horizon is 20"):
        p.step(s, g, Prediction(mean=np.zeros((1, 10, 2))))
    with pytest.raises(ValueError, match=r"prediction\.cov must have shape"):
        p.step(s, g, Prediction(mean=np.zeros((1, 20, 2)), cov=np.zeros((1, 20, 2))))
    bad = np.tile(np.array([[1.0, 2.0], [2.0, 1.0]]), (1, 20, 1, 1))
    with pytest.raises(ValueError, match="positive semi-definite"):
        p.step(s, g, Prediction(mean=np.zeros((1, 20, 2)), cov=bad))
    nan = np.zeros((1, 20, 2))
    nan[0, 3, 1] = np.nan
    with pytest.raises(ValueError, match=r"prediction\.mean contains NaN"):
        p.step(s, g, Prediction(mean=nan))
    with pytest.raises(ValueError, match=r"must be an xrdt\.types\.Prediction"):
        p.step(s, g, np.zeros((1, 20, 2)))


def test_covariances_are_checked_per_person():
    """[[0, 0], [0, -1]] is invalid, and a large Σ of one person must not hide it."""
    p = HAMPPI(SMALL, seed=0)
    s, g, mean = np.zeros(3), np.array([5.0, 0.0]), np.zeros((2, 20, 2))
    cov = np.tile(np.eye(2) * 0.01, (2, 20, 1, 1))
    cov[1, 7] = [[0.0, 0.0], [0.0, -1.0]]
    with pytest.raises(ValueError, match=r"prediction\.cov\[1, 7\] must be positive semi-definite"):
        p.step(s, g, Prediction(mean=mean, cov=cov))
    cov[1, 7] = [[1e-4, 0.0], [0.0, -5e-5]]
    cov[0] = np.eye(2) * 100.0  # one person's large Σ
    with pytest.raises(ValueError, match=r"prediction\.cov\[1, 7\]"):
        p.step(s, g, Prediction(mean=mean, cov=cov))
    cov[1, 7] = [[1e-4, 0.0], [1e-6, 1e-4]]
    with pytest.raises(ValueError, match=r"prediction\.cov\[1, 7\] must be symmetric"):
        p.step(s, g, Prediction(mean=mean, cov=cov))


def test_complex_inputs_are_rejected():
    p = HAMPPI(SMALL, seed=0)
    with pytest.raises(ValueError, match="state must be real"):
        p.step(np.array([0.0, 0.0, 1j]), [5.0, 0.0])
    with pytest.raises(ValueError, match=r"prediction\.mean must be real"):
        p.step(np.zeros(3), [5.0, 0.0], Prediction(mean=np.zeros((1, 20, 2)) + 0j))


def test_goal_yaw_is_honoured():
    """A (3,) goal's yaw matters: ±π/2 end with opposite headings, 0 and π differ."""

    def run(goal: list[float]) -> np.ndarray:
        p = HAMPPI(MPPIConfig(num_samples=256), seed=0)
        s = np.zeros(3)
        for _ in range(80):
            s = p.step(s, np.array(goal)).trajectory[1].numpy().astype(float)
        return s

    up, down = run([2.0, 0.0, np.pi / 2]), run([2.0, 0.0, -np.pi / 2])
    assert up[2] > 0.5 and down[2] < -0.5
    assert np.linalg.norm(up[:2] - [2.0, 0.0]) < 0.2
    a = HAMPPI(SMALL, seed=0).step(np.zeros(3), [2.0, 0.0, 0.0])
    b = HAMPPI(SMALL, seed=0).step(np.zeros(3), [2.0, 0.0, np.pi])
    assert not torch.equal(a.controls, b.controls)


@pytest.mark.parametrize(
    ("update", "field"),
    [
        ({"noise_std": (float("nan"), 0.6)}, "noise_std"),
        ({"u_init": (0.0, float("inf"))}, "u_init"),
        ({"dt": float("nan")}, "dt"),
        ({"temperature": float("inf")}, "temperature"),
        ({"robot_radius": float("nan")}, "robot_radius"),
        ({"risk": {"penalty": float("inf")}}, "risk.penalty"),
        ({"cost_params": {"obstacle": {"collision": float("nan")}}}, "obstacle.collision"),
        ({"dt": 0.1 + 1j}, "dt"),
    ],
)
def test_non_finite_config_values_are_errors_naming_the_field(update, field):
    with pytest.raises(ValueError, match=re.escape(field)):
        MPPIConfig(**update)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"world": [[0, 0], [1, 0], [1, 1]]}, "world must be an xrdt.geometry.World"),
        ({"device": "foo"}, "device must be 'cpu', 'cuda'"),
        ({"seed": "abc"}, "seed must be an integer"),
        ({"robot": "husky"}, "robot must be an xrdt.robot.Unicycle"),
    ],
)
def test_bad_constructor_arguments_name_the_argument(kwargs, match):
    with pytest.raises(ValueError, match=re.escape(match)):
        HAMPPI(SMALL, **kwargs)


def test_longer_predictions_are_truncated():
    p = HAMPPI(SMALL, seed=0)
    plan = p.step(np.zeros(3), [5.0, 0.0], _pred(1, 40))
    assert plan.controls.shape == (20, 2)


finite = st.floats(-20, 20, allow_nan=False)


@given(
    x=finite,
    y=finite,
    yaw=st.floats(-3.14, 3.14),
    gx=finite,
    gy=finite,
    px=finite,
    py=finite,
    spread=st.floats(0.0, 3.0),
    seed=st.integers(0, 10),
)
@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
def test_controls_always_finite_and_within_limits(x, y, yaw, gx, gy, px, py, spread, seed):
    world = World.corridor(width=2.5)
    p = HAMPPI(SMALL, world=world, seed=seed)
    N = SMALL.horizon
    mean = np.tile([px, py], (1, N, 1)).astype(float)
    cov = np.tile(np.eye(2) * spread**2, (1, N, 1, 1))
    prev = torch.zeros(2)
    for _ in range(3):
        plan = p.step([x, y, yaw], [gx, gy], Prediction(mean=mean, cov=cov))
        u = plan.controls
        assert torch.isfinite(u).all() and torch.isfinite(plan.trajectory).all()
        assert (
            float(u[:, 0].min()) >= HUSKY.v_min - 1e-6
            and float(u[:, 0].max()) <= HUSKY.v_max + 1e-6
        )
        assert float(u[:, 1].abs().max()) <= HUSKY.omega_max + 1e-6
        du = plan.control - prev
        assert abs(float(du[0])) <= HUSKY.accel_max * SMALL.dt + 1e-5
        assert abs(float(du[1])) <= HUSKY.alpha_max * SMALL.dt + 1e-5
        prev = plan.control


def test_all_samples_unsafe_returns_safest_and_says_so():
    # A person standing on the robot for the whole horizon: every sample violates (holding
    # still too, without passive safety; with it, holding is admissible and is chosen).
    N = SMALL.horizon
    pred = Prediction(mean=np.zeros((1, N, 2)), cov=np.tile(np.eye(2) * 0.01, (1, N, 1, 1)))
    active = SMALL.model_copy(deep=True)
    active.risk.passive_safety = False
    plan = HAMPPI(active, seed=0).step(np.zeros(3), [5.0, 0.0], pred)
    assert plan.info["all_unsafe"] is True
    assert "safest" in plan.info["warning"]
    assert torch.isfinite(plan.control).all()
    # With passive safety a robot at rest may hold; one driving at 1 m/s into a person 0.3 m
    # ahead cannot stop in time, and every sample violates.
    moving = HAMPPI(SMALL, seed=0)
    moving.last_control = torch.tensor([1.0, 0.0])
    ahead = Prediction(mean=np.tile([[0.3, 0.0]], (1, N, 1)), cov=pred.cov)
    assert moving.step(np.zeros(3), [5.0, 0.0], ahead).info["all_unsafe"] is True


def test_same_seed_same_numbers():
    enc = oncoming_encounter(2)
    # Without passive safety: with it the robot holds still here, whatever the seed.
    cfg = MPPIConfig(num_samples=128)
    cfg.risk.passive_safety = False
    a = HAMPPI(cfg, world=enc.world, seed=3)
    b = HAMPPI(cfg, world=enc.world, seed=3)
    for _ in range(3):
        pa = a.step(enc.state, enc.goal, enc.prediction)
        pb = b.step(enc.state, enc.goal, enc.prediction)
        assert torch.equal(pa.controls, pb.controls)
    c = HAMPPI(cfg, world=enc.world, seed=4)
    assert not torch.equal(c.step(enc.state, enc.goal, enc.prediction).controls, pa.controls)


def test_nominal_and_stop_samples_are_always_evaluated():
    # With K = 2 the only samples are the nominal and the stop sequence, so no randomness is left.
    cfg = MPPIConfig(num_samples=2, horizon=20)
    a = VanillaMPPI(cfg, seed=1).step(np.zeros(3), [5.0, 0.0])
    b = VanillaMPPI(cfg, seed=2).step(np.zeros(3), [5.0, 0.0])
    assert torch.equal(a.controls, b.controls)


def test_reset_forgets_the_nominal_sequence():
    p = VanillaMPPI(SMALL, seed=0)
    for _ in range(5):
        p.step(np.zeros(3), [5.0, 0.0])
    p.reset()
    assert float(p.U.abs().sum()) == 0.0 and float(p.last_control.abs().sum()) == 0.0


def test_config_files(tmp_path: Path):
    toml = tmp_path / "p.toml"
    toml.write_text("[planner]\nnum_samples = 256\n[planner.risk]\nsigma = 0.1\n")
    cfg = MPPIConfig.from_file(toml)
    assert cfg.num_samples == 256 and cfg.risk.sigma == 0.1 and cfg.horizon == 40
    yml = tmp_path / "p.yaml"
    yml.write_text("horizon: 30\ncost_params:\n  goal: {weight: 2.0}\n")
    cfg = MPPIConfig.from_file(yml)
    assert cfg.cost_params["goal"].weight == 2.0 and cfg.cost_params["goal"].terminal_weight == 10
    assert cfg.cost_params["obstacle"].margin == 0.3  # terms not given keep their defaults
    bad = tmp_path / "bad.toml"
    bad.write_text("num_sampels = 3\n")
    with pytest.raises(ValueError, match="num_sampels"):
        MPPIConfig.from_file(bad)
    with pytest.raises(FileNotFoundError):
        MPPIConfig.from_file(tmp_path / "missing.toml")
    with pytest.raises(ValueError, match="sg_window must be odd"):
        MPPIConfig(sg_window=8)


def test_paper_defaults():
    cfg = MPPIConfig()
    assert (cfg.num_samples, cfg.horizon, cfg.dt, cfg.temperature) == (1024, 40, 0.1, 1.0)
    assert cfg.noise_std == (0.3, 0.6) and cfg.risk.sigma == 0.05 and cfg.risk.mc_samples == 1000
    assert (cfg.sg_window, cfg.sg_order) == (9, 2) and cfg.safety_radius == pytest.approx(0.8)


def test_cuda_unavailable_is_a_clear_error():
    if torch.cuda.is_available():
        pytest.skip("a GPU is present")
    with pytest.raises(ValueError, match="no CUDA GPU"):
        HAMPPI(SMALL, device="cuda")


@pytest.mark.cuda
@pytest.mark.parametrize("cls", [VanillaMPPI, HAMPPI, DRAMPPI])
def test_runs_on_cuda(cls, cuda_device):
    enc = oncoming_encounter(2)
    p = cls(MPPIConfig(num_samples=256), world=enc.world, seed=0, device=cuda_device)
    plan = p.step(enc.state, enc.goal, enc.prediction)
    assert plan.control.device.type == "cuda" and torch.isfinite(plan.control).all()


def test_configs_are_validated_on_assignment_and_files_name_the_field(tmp_path: Path):
    cfg = MPPIConfig()
    with pytest.raises(ValueError, match="density_samples"):
        cfg.risk.density_samples = -3
    f = tmp_path / "p.yaml"
    f.write_text("planner:\n  risk: {sigma: 2.0}\n")
    with pytest.raises(ValueError, match=r"invalid planner config .*risk\.sigma"):
        MPPIConfig.from_file(f)


def test_plan_info_breaks_the_cost_down_per_term():
    enc = oncoming_encounter(horizon=20)
    plan = HAMPPI(SMALL, world=enc.world, seed=0).step(enc.state, enc.goal, enc.prediction)
    terms = plan.info["cost_terms"]
    assert {"goal", "control", "preference", "pedestrian", "obstacle", "chance"} <= set(terms)
    assert all(v["weighted"] >= 0 and v["best"] >= 0 for v in terms.values())
    assert plan.info["min_cost"] == pytest.approx(sum(v["best"] for v in terms.values()), rel=1e-4)
    plan = VanillaMPPI(SMALL, seed=0).step(np.zeros(3), [5.0, 0.0])
    assert "chance" not in plan.info["cost_terms"] and "obstacle" not in plan.info["cost_terms"]


def test_chance_mode_is_checked():
    with pytest.raises(ValueError, match="chance must be"):
        HAMPPI(SMALL, chance="sometimes")
    assert HAMPPI(SMALL, chance=None).chance is None


def test_cost_terms_are_chosen_by_name():
    cfg = SMALL.model_copy(update={"costs": ["goal", "control"]})
    plan = VanillaMPPI(cfg, world=World.corridor(), seed=0).step(np.zeros(3), [5.0, 0.0])
    assert set(plan.info["cost_terms"]) == {"goal", "control"}
    with pytest.raises(ValueError, match="unknown cost term 'comfort'"):
        VanillaMPPI(SMALL.model_copy(update={"costs": ["goal", "comfort"]}))


def test_each_cost_term_declares_and_validates_its_own_parameters(tmp_path: Path):
    cfg = MPPIConfig()
    assert set(cfg.cost_params) == {
        "goal",
        "control",
        "preference",
        "pedestrian",
        "obstacle",
        "lane",
    }
    with pytest.raises(ValueError, match="weight"):
        cfg.cost_params["goal"].weight = -1.0  # validated on assignment
    with pytest.raises(ValueError, match="unknown cost term 'comfort'"):
        MPPIConfig(cost_params={"comfort": {"weight": 1.0}})
    with pytest.raises(ValueError, match="unknown cost term 'comfort'"):
        MPPIConfig(costs=["goal", "comfort"])
    f = tmp_path / "p.yaml"
    f.write_text("planner:\n  cost_params:\n    pedestrian: {margin: -0.1, weigth: 3}\n")
    with pytest.raises(ValueError, match=r"pedestrian\.margin.*pedestrian\.weigth"):
        MPPIConfig.from_file(f)
    # A term's parameters change what it costs: a wider pedestrian margin costs more (without
    # passive safety, under which the wide margin makes the robot hold, at no pedestrian cost).
    enc = oncoming_encounter(horizon=20)
    narrow = SMALL.model_copy(deep=True)
    narrow.risk.passive_safety = False
    wide = narrow.model_copy(deep=True)
    wide.cost_params["pedestrian"].margin = 1.5
    a = VanillaMPPI(narrow, world=enc.world, seed=0).step(enc.state, enc.goal, enc.prediction)
    b = VanillaMPPI(wide, world=enc.world, seed=0).step(enc.state, enc.goal, enc.prediction)
    assert (
        b.info["cost_terms"]["pedestrian"]["weighted"]
        > a.info["cost_terms"]["pedestrian"]["weighted"]
    )
    # The config round-trips through a dict (as the YAML files do).
    again = MPPIConfig.model_validate(wide.model_dump())
    assert again.cost_params["pedestrian"].margin == 1.5


def test_a_new_cost_term_is_one_class_plus_one_registry_line():
    from pydantic import Field

    from xrdt.planning.costs import COST_TERMS, CostTerm, RolloutBatch, TermParams

    class ComfortParams(TermParams):
        weight: float = Field(3.0, ge=0)

    class ComfortCost(CostTerm):
        name = "comfort_test"
        Params = ComfortParams

        def __init__(self, params, ctx):
            self.p = params

        def stage(self, batch: RolloutBatch) -> torch.Tensor:
            return self.p.weight * batch.controls[..., 1] ** 2

    COST_TERMS.register("comfort_test", ComfortCost, "yaw-rate comfort (test)")
    try:
        cfg = SMALL.model_copy(update={"costs": ["goal", "comfort_test"]})
        cfg = MPPIConfig.model_validate(
            {**cfg.model_dump(), "cost_params": {"comfort_test": {"weight": 5.0}}}
        )
        assert cfg.cost_params["comfort_test"].weight == 5.0
        plan = VanillaMPPI(cfg, seed=0).step(np.zeros(3), [5.0, 0.0])
        assert set(plan.info["cost_terms"]) == {"goal", "comfort_test"}
    finally:
        COST_TERMS.unregister("comfort_test")


def test_wall_margin_is_derived_from_the_hold_the_grid_and_the_noise():
    from xrdt.planning.costs.obstacle import hard_window, wall_margin

    # Husky at 10 Hz, 2 cm grid, the benchmark's noise: 0.05 (hold) + 0.014 (grid) + 0.006.
    assert wall_margin(1.0, 0.1, 0.02 * 0.7072, (0.02, 0.05)) == pytest.approx(0.0702, abs=1e-3)
    assert wall_margin(1.0, 0.1, 0.0, (0.0, 0.0)) == pytest.approx(0.05)
    assert hard_window(0.1, 1.0, 3.0) == pytest.approx(2 * (0.1 + 1 / 3))


def test_walls_are_a_hard_constraint_and_a_blocked_robot_brakes():
    # Driving at 1 m/s straight at a wall 1.2 m ahead: the plan keeps the derived margin.
    wall = World(polygons=[World.box((2.1, 0.0), (0.2, 6.0))])
    p = VanillaMPPI(SMALL, world=wall, seed=0)
    p.last_control = torch.tensor([1.0, 0.0])
    plan = p.step([0.4, 0.0, 0.0], [6.0, 0.0])
    term = next(t for t in p.terms if t.name == "obstacle")
    clear = wall.sdf(plan.trajectory[1 : 1 + term.hard_steps, :2].double()) - 0.5
    assert float(clear.min()) >= term.hard_margin - 1e-3 and not plan.info["all_blocked"]
    # Boxed in, 5 cm from every wall and moving: every sample breaks the margin (none can stop
    # without closing in), so the robot brakes and holds.
    box = World(
        polygons=[
            World.box((0, 0.65), (3, 0.2)),
            World.box((0, -0.65), (3, 0.2)),
            World.box((0.65, 0), (0.2, 3)),
            World.box((-0.65, 0), (0.2, 3)),
        ]
    )
    p = VanillaMPPI(SMALL, world=box, seed=0)
    p.last_control = torch.tensor([0.5, 0.0])
    plan = p.step([0.0, 0.0, 0.0], [6.0, 0.0])
    assert plan.info["all_blocked"] and "braking" in plan.info["warning"]
    assert float(plan.control[0]) < 0.5 - 0.2  # decelerating at the limit (3 m/s² · 0.1 s)
    # The soft-only configuration (hard: false) has no such guard.
    soft = SMALL.model_copy(deep=True)
    soft.cost_params["obstacle"].hard = False
    assert not VanillaMPPI(soft, world=box, seed=0).step([0, 0, 0], [6, 0]).info["all_blocked"]


def test_goal_distance_goes_round_obstacles():
    from xrdt.geometry import GeodesicField, shortest_free_path

    world = World.corridor(length=14.0, width=4.0, x0=-2.0, obstacles=[World.box((4, 0), (1, 1.2))])
    field = GeodesicField(world, [8.0, 0.0], 0.5)
    behind = torch.tensor([[2.5, 0.0], [8.0, 0.0]])
    d = field(behind)
    assert float(d[1]) == pytest.approx(0.0, abs=0.1)
    ref = shortest_free_path(world, [2.5, 0.0], [8.0, 0.0], 0.5)
    assert float(d[0]) == pytest.approx(ref, rel=0.03) and ref > 5.5 + 0.5  # longer than straight
    # Its direction is the bearing along that path: round the box, not through it; in the
    # open (line of sight to the goal) it is the straight line's.
    u = field.direction(torch.tensor([[2.5, 0.3], [6.5, 1.0]]))
    assert torch.linalg.vector_norm(u, dim=-1).tolist() == pytest.approx([1.0, 1.0], abs=1e-5)
    assert float(u[0, 1]) > 0.5  # up round the box (the nearer side), not at its face
    straight = torch.tensor([1.5, -1.0]) / math.hypot(1.5, 1.0)
    assert float(u[1] @ straight) > 0.9999  # the straight line where the goal is in sight
    # HA-MPPI drives round the box rather than stopping in front of it.
    from xrdt.sim import run_episode

    res = run_episode(
        HAMPPI(MPPIConfig(num_samples=512), world=world, seed=0), [0, 0, 0], [8, 0], max_time=25
    )
    assert res.outcome == "goal"


def test_heading_preference_points_along_free_space():
    """Beside a doorway the goal lies through the doorway: facing it costs less than facing the
    wall between robot and goal, which the straight-line bearing would prefer."""
    from xrdt.planning.costs.base import CostContext, RolloutBatch
    from xrdt.planning.costs.preference import PreferenceCost, PreferenceParams
    from xrdt.sim.scenario import load_scenario

    world = load_scenario("doorway").sample(0).world  # 5 m halls, a 1.6 m doorway at x = 6
    ctx = CostContext(sdf=None, robot_radius=0.5, safety_radius=0.8, world=world)

    def cost(geodesic: bool, yaw: float) -> float:
        term = PreferenceCost(PreferenceParams(geodesic=geodesic, spin=0.0), ctx)
        states = torch.tensor([[[5.0, -1.9, yaw], [5.0, -1.9, yaw]]])
        batch = RolloutBatch(
            states=states,
            controls=torch.zeros(1, 1, 2),
            previous=torch.zeros(2),
            goal=torch.tensor([12.0, -1.9, float("nan")]),
            ped_mean=torch.zeros(0, 1, 2),
            ped_cov=None,
            dt=0.1,
        )
        return float(term.stage(batch).sum())

    at_door, at_wall = 1.2, 0.0  # the doorway's gap is up and to the right; the goal straight on
    assert cost(True, at_door) < cost(True, at_wall)
    assert cost(False, at_door) > cost(False, at_wall)
