"""Batched planning (MPPIPlanner.step_batch): B problems at once plan as B unbatched planners
with the same seeds do, for every cost term, the chance constraint's critical region and
quadrature, waiting in front of passages and the guide samples."""

import numpy as np
import pytest
import torch

from xrdt.geometry import World
from xrdt.planning import HAMPPI, MPPIConfig, VanillaMPPI
from xrdt.sim.scenario import load_scenario
from xrdt.types import Prediction

CORRIDOR = load_scenario("corridor").world.build()
DOORWAY = load_scenario("doorway").world.build()
# A table between the start and the goal in an open room: the guides' world.
ROOM = World([World.box((4.0, 0.0), (1.6, 1.2)), World.box((4.0, -3.1), (8.4, 0.2))])


def _people(rng: np.random.Generator, h: int, at: np.ndarray, n: int = 40) -> Prediction:
    """h people walking towards `at` from 2-5 m away, with growing anisotropic covariances."""
    if h == 0:
        return Prediction.empty(n)
    t = np.arange(1, n + 1) * 0.1
    start = (
        at[:2] + rng.uniform(2.0, 5.0, (h, 1)) * np.array([1.0, 0.0]) + rng.normal(0, 0.3, (h, 2))
    )
    vel = np.array([-1.2, 0.0]) + rng.normal(0, 0.1, (h, 2))
    mean = start[:, None] + vel[:, None] * t[None, :, None]
    cov = np.zeros((h, n, 2, 2))
    cov[..., 0, 0] = (0.05 + 0.15 * t) ** 2
    cov[..., 1, 1] = (0.03 + 0.06 * t) ** 2
    cov[..., 0, 1] = cov[..., 1, 0] = 0.3 * np.sqrt(cov[..., 0, 0] * cov[..., 1, 1])
    return Prediction(mean=mean, cov=cov)


CASES = {
    # world, states, goals, people per problem
    "corridor": (CORRIDOR, [[0.0, 0.0, 0.0], [1.0, 0.3, 0.1], [2.0, -0.4, -0.2], [0.5, 0.0, 0.0]],
                 [[16.0, 0.0], [16.0, 0.0], [10.0, 0.5], [16.0, 0.0]], [2, 1, 0, 3]),
    "doorway": (DOORWAY, None, None, [1, 2, 0]),
    "room": (ROOM, [[1.0, 0.0, 0.0], [6.0, 1.5, 0.0], [1.0, 0.5, 0.0]],
             [[7.0, 0.3], [7.0, 0.3], [7.0, 0.3, 0.0]], [0, 1, 1]),
}  # fmt: skip


def _problems(name: str):
    world, states, goals, people = CASES[name]
    if states is None:  # the doorway: towards the door from its scenario's start
        spec = load_scenario("doorway")
        start = np.array(spec.robot.start, dtype=float)
        states = [start + np.array([dx, 0.0, 0.0]) for dx in (0.0, 0.5, 1.0)]
        goals = [np.array(spec.robot.goal, dtype=float)] * 3
    return world, np.asarray(states, float), [np.asarray(g, float) for g in goals], people


@pytest.mark.parametrize("name", list(CASES))
@pytest.mark.parametrize("cls", [HAMPPI, VanillaMPPI], ids=["ha-mppi", "mppi"])
def test_a_batch_plans_each_problem_as_the_unbatched_planner_does(name, cls):
    world, states, goals, people = _problems(name)
    B = len(people)
    cfg = MPPIConfig(num_samples=128, dtype="float64")
    seeds = [11 + 7 * b for b in range(B)]
    single = [cls(cfg, world=world, seed=sd) for sd in seeds]
    batch = cls(cfg, world=world, seed=seeds, batch=B)
    rng = np.random.default_rng(3)
    x = states.copy()
    flags = {"waiting": 0, "all_unsafe": 0}
    for _ in range(6):
        preds = [_people(rng, h, x[b]) for b, h in enumerate(people)]
        same_kind = len({g.size for g in goals}) == 1
        got = batch.step_batch(x, np.stack(goals) if same_kind else _goals3(goals), preds)
        for b in range(B):
            want = single[b].step(x[b], goals[b], preds[b])
            torch.testing.assert_close(got.controls[b], want.controls, rtol=0, atol=1e-9)
            torch.testing.assert_close(got.trajectory[b], want.trajectory, rtol=0, atol=1e-9)
            assert bool(got.info["all_unsafe"][b]) == want.info["all_unsafe"]
            assert bool(got.info["all_blocked"][b]) == want.info["all_blocked"]
            assert bool(got.info["waiting"][b]) == ("waiting_at" in want.info)
            flags["waiting"] += "waiting_at" in want.info
            flags["all_unsafe"] += want.info["all_unsafe"]
        x = got.trajectory[:, 1].numpy()
    if cls is HAMPPI:
        print(f"\n{name}: steps waiting in front of a door {flags['waiting']}, "
              f"all-unsafe fallbacks {flags['all_unsafe']}")  # fmt: skip


def _goals3(goals: list[np.ndarray]) -> np.ndarray:
    """Goals of mixed kinds as (B, 3), NaN yaw for those without one."""
    return np.stack([g if g.size == 3 else np.append(g, np.nan) for g in goals])


def test_batch_inputs_are_checked_and_named():
    p = HAMPPI(MPPIConfig(num_samples=32), world=None, seed=0, batch=2)
    with pytest.raises(ValueError, match="states"):
        p.step_batch(np.zeros((3, 3)), np.zeros((2, 2)))
    with pytest.raises(ValueError, match="goals"):
        p.step_batch(np.zeros((2, 3)), np.zeros((3, 2)))
    with pytest.raises(ValueError, match="one per problem"):
        p.step_batch(np.zeros((2, 3)), np.ones((2, 2)), [None])
    with pytest.raises(ValueError, match="call step_batch"):
        p.step(np.zeros(3), np.ones(2))
    with pytest.raises(ValueError, match="batch=B"):
        HAMPPI(MPPIConfig(num_samples=32)).step_batch(np.zeros((1, 3)), np.ones((1, 2)))
    with pytest.raises(ValueError, match="2 seeds for a batch of 3"):
        HAMPPI(MPPIConfig(num_samples=32), seed=[1, 2], batch=3)
    with pytest.raises(ValueError, match="batch must be a positive integer"):
        HAMPPI(MPPIConfig(num_samples=32), batch=0)
    rng = np.random.default_rng(0)
    mixed = [_people(rng, 1, np.zeros(3)), Prediction(mean=np.zeros((1, 40, 2)))]
    with pytest.raises(ValueError, match="all have covariances or all have none"):
        p.step_batch(np.zeros((2, 3)), np.ones((2, 2)), mixed)


def test_per_problem_sides_plan_as_planners_configured_with_each_side():
    """`sides` (+1 right, −1 left) gives each problem the lane term of a planner configured with
    that side, so strategies that differ only in it share one batched call."""
    world, states, goals, _ = _problems("corridor")
    base = MPPIConfig(num_samples=128, dtype="float64")
    left = base.model_copy(update={"cost_params": {**base.cost_params, "lane": base.cost_params[
        "lane"].model_copy(update={"side": "left"})}})  # fmt: skip
    sides = [1.0, -1.0, -1.0, 1.0]
    seeds = [3 + b for b in range(4)]
    single = [HAMPPI(left if sd < 0 else base, world=world, seed=seeds[b])
              for b, sd in enumerate(sides)]  # fmt: skip
    batch = HAMPPI(base, world=world, seed=seeds, batch=4)
    right_1 = HAMPPI(base, world=world, seed=seeds[1])  # problem 1 keeping right instead
    t = 0.1 * np.arange(1, 41)
    x = states.copy()
    differs = 0.0
    for _ in range(4):
        # someone 7 m ahead of each robot on its line, walking towards it at 1 m/s
        preds = [Prediction(mean=(x[b, :2] + [7.0, 0.0])[None, None] + np.stack(
            (-t, 0 * t), -1)[None]) for b in range(4)]  # fmt: skip
        got = batch.step_batch(x, np.stack(goals), preds, sides=sides)
        for b in range(4):
            want = single[b].step(x[b], goals[b], preds[b])
            torch.testing.assert_close(got.controls[b], want.controls, rtol=0, atol=1e-9)
        plain = right_1.step(x[1], goals[1], preds[1])
        differs = max(differs, float((plain.trajectory[-1, 1] - got.trajectory[1, -1, 1]).abs()))
        x = got.trajectory[:, 1].numpy()
    assert differs > 0.1, "keeping left hardly changed the plan: the test shows nothing"
    with pytest.raises(ValueError, match=r"sides must be \(4,\) values of \+1"):
        batch.step_batch(x, np.stack(goals), sides=[1, 0, 1, 1])


def test_local_goals_in_a_batch_plan_as_unbatched_local_goals():
    """Problems with local targets (straight lines, `local_goals`) beside ones with the robot's
    own goal (geodesic) plan as unbatched planners told `local_goal` do."""
    world, states, _, _ = _problems("corridor")
    goals = [np.array([16.0, 0.0]), np.array([3.0, -0.8]), np.array([16.0, 0.0]),
             np.array([2.5, 0.9])]  # fmt: skip
    local = [False, True, False, True]
    cfg = MPPIConfig(num_samples=128, dtype="float64")
    seeds = [21 + b for b in range(4)]
    single = [HAMPPI(cfg, world=world, seed=sd) for sd in seeds]
    batch = HAMPPI(cfg, world=world, seed=seeds, batch=4)
    rng = np.random.default_rng(2)
    x = states.copy()
    for _ in range(4):
        preds = [_people(rng, 1, x[b]) for b in range(4)]
        got = batch.step_batch(x, np.stack(goals), preds, local_goals=local)
        for b in range(4):
            want = single[b].step(x[b], goals[b], preds[b], local_goal=local[b])
            torch.testing.assert_close(got.controls[b], want.controls, rtol=0, atol=1e-9)
        x = got.trajectory[:, 1].numpy()


def test_advance_shifts_the_nominal_by_the_steps_executed():
    """`advance=a`: the robots execute a controls before the next call, so the nominal is the
    plan from step a on (its last control held for the a − 1 steps beyond it, then u_init) and
    the previous control is the a-th."""
    cfg = MPPIConfig(num_samples=64, dtype="float64")
    p = HAMPPI(cfg, world=CORRIDOR, seed=[1, 2], batch=2)
    x = np.array([[0.0, 0.0, 0.0], [1.0, 0.2, 0.0]])
    plan = p.step_batch(x, np.array([[16.0, 0.0]] * 2), advance=3)
    torch.testing.assert_close(p.U[:, :-3], plan.controls[:, 3:], rtol=0, atol=0)
    torch.testing.assert_close(p.last_control, plan.controls[:, 2], rtol=0, atol=0)
    # the plan's last control held, then u_init appended as in a one-step shift
    torch.testing.assert_close(p.U[:, -3:-1], plan.controls[:, -1:].expand(2, 2, 2))
    assert bool((p.U[:, -1] == 0).all())
    with pytest.raises(ValueError, match=r"advance must be a number of steps in \[1, 40\]"):
        p.step_batch(x, np.array([[16.0, 0.0]] * 2), advance=0)


def test_an_int_seed_gives_problem_b_the_seed_plus_b():
    cfg = MPPIConfig(num_samples=64, dtype="float64")
    batch = HAMPPI(cfg, world=CORRIDOR, seed=5, batch=3)
    x = np.array([[0.0, 0.0, 0.0]] * 3)
    got = batch.step_batch(x, np.array([[16.0, 0.0]] * 3))
    want = HAMPPI(cfg, world=CORRIDOR, seed=7).step(x[2], np.array([16.0, 0.0]))
    torch.testing.assert_close(got.controls[2], want.controls, rtol=0, atol=1e-9)
    assert [g.initial_seed() for g in batch.generators] == [5, 6, 7]


def test_the_all_unsafe_fallback_is_per_problem():
    """A person standing against the robot makes every sample unsafe in problem 0 only: its
    fallback update, and the others' ordinary one, are the unbatched planners'. (Without
    passive safety: holding still would otherwise always be admissible.)"""
    cfg = MPPIConfig(num_samples=128, dtype="float64", risk={"passive_safety": False})
    x = np.array([[0.0, 0.0, 0.0], [1.0, 0.2, 0.0], [3.0, -0.3, 0.0]])
    goal = np.array([16.0, 0.0])
    near = np.zeros((1, 40, 2))
    near[0, :, 0] = 0.7
    cov = np.broadcast_to(np.diag([0.09, 0.04]), (1, 40, 2, 2)).copy()
    far = _people(np.random.default_rng(1), 1, x[1])
    preds = [Prediction(mean=near, cov=cov), far, Prediction(mean=near + 20.0, cov=cov)]
    batch = HAMPPI(cfg, world=CORRIDOR, seed=[1, 2, 3], batch=3)
    got = batch.step_batch(x, np.stack([goal] * 3), preds)
    assert got.info["all_unsafe"].tolist() == [True, False, False]
    for b in range(3):
        want = HAMPPI(cfg, world=CORRIDOR, seed=b + 1).step(x[b], goal, preds[b])
        assert want.info["all_unsafe"] == (b == 0)
        torch.testing.assert_close(got.controls[b], want.controls, rtol=0, atol=1e-9)
