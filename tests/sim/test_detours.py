"""A person blocked by a still robot walks round it (sim/detours.py)."""

import numpy as np
import pytest

from xrdt.geometry import World
from xrdt.sim.detours import DetourParams, robot_polygon
from xrdt.sim.orca import OrcaCrowd
from xrdt.sim.pedestrians import SocialForceCrowd, SocialForceParams, Walker

ROBOT = np.array([0.2, 0.0])


def _world():
    return World.corridor(length=12.0, width=4.0, x0=-2.0)


def _walk(crowd, steps=200, robot=ROBOT):
    """Steps of 0.1 s next to a robot of radius 0.5 m at rest; returns the least centre
    distance to it, m."""
    least = np.inf
    for _ in range(steps):
        crowd.step(0.1, robot, np.zeros(2), 0.5)
        least = min(least, float(np.linalg.norm(crowd.pos - robot[None], axis=1).min()))
    return least


def _blocked_walker(goals=((0.0, 0.0), (0.0, 1.5), (-1.5, 1.5))):
    # The first via point lies under the robot's body; the straight drive points through it.
    return Walker(np.array([4.0, 0.0]), np.array(goals, dtype=float), speed=1.2)


def test_a_person_whose_via_point_the_robot_stands_on_walks_round_it():
    c = SocialForceCrowd([_blocked_walker()], _world())
    least = _walk(c)
    assert c.done[0] and c.stats()["detours"] == 1.0
    assert least > 0.8  # never through the robot's body (0.5 + 0.3 m)
    # Without the rule the same person pushes on at the robot until the end.
    stuck = SocialForceCrowd([_blocked_walker()], _world(), SocialForceParams(detour=None))
    _walk(stuck)
    assert not stuck.done[0] and stuck.pos[0, 0] > 1.0 and "detours" not in stuck.stats()


def test_orca_people_walk_round_it_too():
    c = OrcaCrowd([_blocked_walker()], _world())
    _walk(c, steps=300)
    assert c.stats()["detours"] >= 1.0
    assert np.linalg.norm(c.pos[0] - [-1.5, 1.5]) < 0.5


def test_a_robot_on_the_last_goal_is_waited_for():
    c = SocialForceCrowd([_blocked_walker(goals=((0.0, 0.0),))], _world())
    _walk(c)
    assert not c.done[0] and c.stats()["detours"] == 0.0
    assert 0.8 < np.linalg.norm(c.pos[0] - ROBOT) < 1.2  # waits in front of it


def test_people_who_are_not_blocked_walk_exactly_as_without_the_rule():
    def crowd(params):
        # Passes 1 m beside the robot at rest, then turns round it at a via point.
        w = Walker(np.array([4.0, 1.0]), np.array([[-1.0, 1.0], [-1.0, -1.5]]), speed=1.2)
        return SocialForceCrowd([w], _world(), params)

    a, b = crowd(SocialForceParams()), crowd(SocialForceParams(detour=None))
    for _ in range(120):
        a.step(0.1, ROBOT, np.zeros(2), 0.5)
        b.step(0.1, ROBOT, np.zeros(2), 0.5)
        assert np.array_equal(a.pos, b.pos)
    assert a.stats()["detours"] == 0.0


def test_the_detour_ends_when_the_robot_moves_away():
    c = SocialForceCrowd([_blocked_walker()], _world())
    for _ in range(100):  # until the person starts round the robot
        c.step(0.1, ROBOT, np.zeros(2), 0.5)
        if c.detours.field[0] is not None:
            break
    assert c.stats()["detours"] == 1.0 and c.detours.field[0] is not None
    c.step(0.1, np.array([-1.5, -1.5]), np.zeros(2), 0.5)
    assert c.detours.field[0] is None


def test_the_robot_polygon_contains_its_disc_and_parameters_are_checked():
    poly = robot_polygon(np.array([1.0, 2.0]), 0.5)
    edge_mid = (poly + np.roll(poly, -1, axis=0)) / 2
    assert np.linalg.norm(edge_mid - [1.0, 2.0], axis=1) == pytest.approx(0.5)
    with pytest.raises(ValueError):
        DetourParams(patience=0.0)
    with pytest.raises(ValueError):
        DetourParams(lag=1.0)
