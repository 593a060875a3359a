"""Narrow passages and waiting in front of them (planning/passages.py)."""

import numpy as np
import pytest
from pydantic import ValidationError

from xrdt.geometry import World
from xrdt.planning import HAMPPI, MPPIConfig
from xrdt.planning.passages import PassageParams, PassageYield, find_passages
from xrdt.sim.scenario import load_scenario
from xrdt.types import Prediction

R, RH = 0.5, 0.3  # Husky and person radii


def _doorway() -> World:
    return load_scenario("doorway_meet").world.build()


def _walker(start, velocity, steps=40, dt=0.1) -> np.ndarray:
    """(1, steps, 2) constant-velocity predicted positions."""
    t = dt * np.arange(1, steps + 1)[:, None]
    return (np.asarray(start, float) + t * np.asarray(velocity, float))[None]


def test_the_doorway_is_a_passage_and_corridors_are_not():
    (door,) = find_passages(_doorway(), 2 * R + 0.05, 2 * (R + RH) + 0.2)
    np.testing.assert_allclose(door.centre, [6.0, 0.0], atol=1e-6)
    assert abs(abs(door.axis[0]) - 1.0) < 1e-9  # the way through is along x
    assert door.width == pytest.approx(1.6)
    assert door.depth == pytest.approx(0.2, abs=0.06)
    for width in (2.0, 2.5):  # a person and the robot pass each other in these
        assert find_passages(World.corridor(width=width), 1.05, 1.8) == []
    # Too narrow for the robot: not a way at all.
    assert find_passages(_doorway(), 1.7, 3.0) == []
    # A concave obstacle whose face towards the other is in two parts (a U open to it).
    u = np.array([[0, 0], [3, 0], [3, 2], [2, 2], [2, 1], [1, 1], [1, 2], [0, 2]], float)
    (gap,) = find_passages(World([u, World.box((1.5, 3.5), (3.0, 0.6))]), 1.05, 1.8)
    assert gap.width == pytest.approx(1.2) and gap.depth > 0


def test_waits_in_front_and_to_the_right_while_someone_comes_through():
    state, goal = np.array([1.0, 0.0, 0.0]), np.array([12.0, 0.0])
    # Someone on the axis: 2 m back from the wall's face at x = 5.9, r + r_h + 0.2 = 1.0 m to
    # the right (−y), facing the opening's centre.
    pose = PassageYield(PassageParams(), _doorway(), R, RH, 0.1).goal(
        state, goal, _walker([9.0, 0.0], [-1.2, 0.0])
    )
    assert pose is not None
    np.testing.assert_allclose(pose[:2], [3.9, -1.0], atol=1e-6)
    assert pose[2] == pytest.approx(np.arctan2(1.0, 2.0))
    # Someone coming out 0.4 m right of the axis: 0.4 m further right; along the edge and
    # beyond: at most w/2 + r + 0.2 = 1.5 m.
    for y, side in ((-0.4, 1.4), (-0.75, 1.5)):
        y_ = PassageYield(PassageParams(), _doorway(), R, RH, 0.1)
        pose = y_.goal(state, goal, _walker([9.0, y], [-1.2, 0.0]))
        np.testing.assert_allclose(pose[:2], [3.9, -side], atol=1e-6)
    # Over one wait the spot only moves further out: someone later on the axis keeps it.
    assert y_.goal(state, goal, _walker([9.0, 0.0], [-1.2, 0.0]))[1] == pytest.approx(-1.5)
    # A fixed offset, and the other way round, where the right is +y.
    fixed = PassageYield(PassageParams(side=1.2), _doorway(), R, RH, 0.1)
    pose = fixed.goal(np.array([11.0, 0.0, np.pi]), np.array([1.0, 0.0]), _walker([3, 0], [1.2, 0]))
    np.testing.assert_allclose(pose[:2], [8.1, 1.2], atol=1e-6)


def test_the_spot_stays_once_the_robot_is_close_to_it():
    goal, far = np.array([12.0, 0.0]), np.array([1.0, 0.0, 0.0])
    near = np.array([2.5, -1.0, 0.0])  # 1.4 m from the first spot (3.9, −1.0)
    for settle, side in ((2.0, 1.0), (0.0, 1.5)):
        y = PassageYield(PassageParams(settle=settle), _doorway(), R, RH, 0.1)
        assert y.goal(far, goal, _walker([9.0, 0.0], [-1.2, 0.0]))[1] == pytest.approx(-1.0)
        # Someone now comes out along the edge: the spot would move 0.5 m right; within
        # `settle` of it the robot keeps its spot (a unicycle reaches it only on an S).
        pose = y.goal(near, goal, _walker([9.0, -0.75], [-1.2, 0.0]))
        assert pose[1] == pytest.approx(-side)
    # A new wait starts afresh, wherever the robot is.
    y = PassageYield(PassageParams(settle=2.0), _doorway(), R, RH, 0.1)
    y.goal(far, goal, _walker([9.0, 0.0], [-1.2, 0.0]))
    y.reset()
    assert y.goal(near, goal, _walker([9.0, -0.75], [-1.2, 0.0]))[1] == pytest.approx(-1.5)


@pytest.mark.parametrize(
    ("state", "walker", "why"),
    [
        ([1.0, 0.0, 0.0], ([7.0, 0.0], [1.2, 0.0]), "walking on through it, away from the robot"),
        ([1.0, 0.0, 0.0], ([9.0, 2.0], [0.0, -1.0]), "crossing the far hall, not the doorway"),
        ([1.0, 0.0, 0.0], None, "nobody predicted"),
        ([8.0, 0.0, 0.0], ([10.0, 0.0], [-1.2, 0.0]), "the robot is already through"),
        ([-0.5, 0.0, 0.0], ([9.0, 0.0], [-1.2, 0.0]), "the doorway is beyond reach (6 m)"),
    ],
)
def test_does_not_wait(state, walker, why):
    y = PassageYield(PassageParams(), _doorway(), R, RH, 0.1)
    mean = np.zeros((0, 40, 2)) if walker is None else _walker(*walker)
    assert y.goal(np.asarray(state), np.array([12.0, 0.0]), mean) is None, why


def test_keeps_waiting_for_hold_seconds_after_the_doorway_clears():
    y = PassageYield(PassageParams(hold=0.5), _doorway(), R, RH, 0.1)
    state, goal = np.array([2.0, -0.5, 0.0]), np.array([12.0, 0.0])
    assert y.goal(state, goal, _walker([9.0, 0.0], [-1.2, 0.0])) is not None
    clear = np.zeros((0, 40, 2))
    held = [y.goal(state, goal, clear) is not None for _ in range(8)]
    assert held == [True] * 5 + [False] * 3
    y.reset()
    assert y.active is None


def test_params_reject_bad_values():
    with pytest.raises(ValidationError, match="back"):
        PassageParams(back=-1.0)
    with pytest.raises(ValidationError, match="settle"):
        PassageParams(settle=-0.5)
    with pytest.raises(ValidationError, match="clearance"):
        MPPIConfig.model_validate({"passages": {"clearance": float("nan")}})
    with pytest.raises(ValidationError, match="extra"):
        MPPIConfig.model_validate({"passages": {"wait": True}})


def test_the_planner_reports_where_it_waits():
    mean = _walker([9.0, 0.0], [-1.2, 0.0]).astype(np.float32)
    pred = Prediction(mean=mean, cov=np.tile(0.01 * np.eye(2, dtype=np.float32), (1, 40, 1, 1)))
    world = _doorway()
    plan = HAMPPI(MPPIConfig(num_samples=128), world=world, seed=0).step([1, 0, 0], [12, 0], pred)
    np.testing.assert_allclose(plan.info["waiting_at"][:2], [3.9, -1.0], atol=1e-5)
    off = MPPIConfig(num_samples=128, passages={"enabled": False})
    plan = HAMPPI(off, world=world, seed=0).step([1, 0, 0], [12, 0], pred)
    assert "waiting_at" not in plan.info


def test_no_passage_no_yield():
    planner = HAMPPI(MPPIConfig(num_samples=16), world=World.corridor(), seed=0)
    assert planner.passages is None  # the 2.5 m corridor has none: nothing to check per step
