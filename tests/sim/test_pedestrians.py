import numpy as np
import pytest

from xrdt.geometry import World
from xrdt.sim.pedestrians import SocialForceCrowd, Walker, ttc_force


def _corridor(width=2.5):
    return World.corridor(length=30.0, width=width, x0=-10.0)


def test_free_walking_reaches_desired_speed():
    c = SocialForceCrowd(
        [Walker(np.array([0.0, 0.0]), np.array([[19.0, 0.0]]), speed=1.3)], _corridor()
    )
    for _ in range(150):
        c.step(0.02)
    assert np.linalg.norm(c.vel[0]) == pytest.approx(1.3, abs=0.02)


def test_head_on_pair_passes_without_contact_and_walls_hold():
    walkers = [
        Walker(np.array([-5.0, 0.05]), np.array([[19.0, 0.0]]), speed=1.3),
        Walker(np.array([5.0, -0.05]), np.array([[-9.0, 0.0]]), speed=1.3),
    ]
    c = SocialForceCrowd(walkers, _corridor())
    min_gap, max_y = np.inf, 0.0
    for _ in range(600):
        c.step(0.02)
        min_gap = min(min_gap, np.linalg.norm(c.pos[0] - c.pos[1]) - 0.6)
        max_y = max(max_y, np.abs(c.pos[:, 1]).max())
    assert min_gap > 0.0
    assert max_y < 1.25 - 0.3  # bodies never cross the walls
    assert c.pos[0, 0] > 5.0 and c.pos[1, 0] < -5.0  # both got past


def test_people_keep_off_the_walls_when_pushed():
    # Two people squeezed against one wall by a robot walking at them.
    walkers = [Walker(np.array([5.0, 0.9]), np.array([[-9.0, 0.9]]), speed=1.3)]
    c = SocialForceCrowd(walkers, _corridor())
    for k in range(300):
        c.step(0.02, robot_pos=np.array([0.02 * k * 0.8, 0.5]), robot_vel=np.array([0.8, 0.0]))
        assert abs(c.pos[0, 1]) + 0.3 < 1.25 + 0.05


def test_plan_aware_and_unaware_differ_as_designed():
    # The robot drives at the person now, but its broadcast plan swerves to +y after 0.5 s.
    T = 0.1 * np.arange(41)
    plan = np.stack([0.8 * T, 0.8 * np.clip((T - 0.5) / 2.0, 0, 1)], -1)
    lateral = {}
    for aware in (False, True):
        w = Walker(np.array([6.0, 0.1]), np.array([[-9.0, 0.1]]), speed=1.2, plan_aware=aware)
        c = SocialForceCrowd([w], _corridor(3.5))
        c.vel[:] = [-1.2, 0.0]
        for _ in range(50):
            c.step(0.02, robot_pos=np.zeros(2), robot_vel=np.array([0.8, 0.0]), robot_plan=plan)
        lateral[aware] = c.vel[0, 1]
    # The plan-aware person moves away from the side the robot will take; the unaware one does not.
    assert lateral[True] < -0.02
    assert lateral[True] < lateral[False] - 0.02


def test_ttc_force_zero_when_not_approaching():
    x = np.array([[2.0, 0.0], [2.0, 0.0]])
    v = np.array([[1.0, 0.0], [-1.0, 0.05]])  # moving apart; approaching
    f = ttc_force(x, v, np.array([0.6, 0.6]), SocialForceCrowd([], None).params)
    assert np.allclose(f[0], 0.0)
    assert f[1, 0] > 0  # pushed back, away from the other


def test_sudden_stop():
    w = Walker(
        np.array([0.0, 0.0]), np.array([[20.0, 0.0]]), speed=1.0, stop_time=2.0, stop_duration=2.0
    )
    c = SocialForceCrowd([w], _corridor())
    speeds = []
    for _ in range(250):
        c.step(0.02)
        speeds.append(np.linalg.norm(c.vel[0]))
    assert speeds[90] > 0.9 and speeds[190] < 0.05 and speeds[-1] > 0.8


def _via_walk(via_reach):
    from xrdt.sim.pedestrians import SocialForceParams

    # Via point (5, 0), then a turn to (5, 6); a wall below y = -1 only.
    world = World(polygons=[np.array([[-2.0, -1.2], [12.0, -1.2], [12.0, -1.0], [-2.0, -1.0]])])
    w = Walker(np.array([0.0, 0.0]), np.array([[5.0, 0.0], [5.0, 6.0]]), speed=1.2)
    crowd = SocialForceCrowd([w], world, params=SocialForceParams(via_reach=via_reach))
    path = []
    for _ in range(400):
        crowd.step(0.02)
        path.append(crowd.pos[0].copy())
    return np.array(path)


def test_people_cut_the_corner_at_a_via_point_they_can_see_past():
    exact, cut = _via_walk(0.3), _via_walk(1.0)
    assert np.linalg.norm(exact - [5.0, 0.0], axis=1).min() < 0.3
    # Corner cutting turns about 1 m early: the walk never comes within 0.5 m of the via point.
    assert np.linalg.norm(cut - [5.0, 0.0], axis=1).min() > 0.5
    assert cut[-1, 1] > exact[-1, 1]  # and is further along afterwards


def test_a_via_point_behind_a_wall_is_not_cut():
    from xrdt.sim.pedestrians import SocialForceParams

    # The leg on from 1 m short of (5, 0) to (5, 6) would cross the wall at x = 4.6.
    wall = np.array([[4.5, 0.5], [4.7, 0.5], [4.7, 8.0], [4.5, 8.0]])
    w = Walker(np.array([0.0, 0.0]), np.array([[5.2, 0.0], [5.2, 6.0]]), speed=1.2)
    crowd = SocialForceCrowd([w], World(polygons=[wall]), params=SocialForceParams(via_reach=1.0))
    for _ in range(600):
        crowd.step(0.02)
        if crowd.wp_index[0] == 1:
            break
    assert crowd.wp_index[0] == 1 and np.linalg.norm(crowd.pos[0] - [5.2, 0.0]) < 0.3
