import numpy as np

from xrdt.geometry import World
from xrdt.sim.orca import OrcaCrowd
from xrdt.sim.pedestrians import Walker


def test_orca_head_on_pass_and_walls():
    world = World.corridor(length=30.0, width=2.5, x0=-10.0)
    walkers = [
        Walker(np.array([-5.0, 0.05]), np.array([[19.0, 0.0]]), speed=1.3),
        Walker(np.array([5.0, -0.05]), np.array([[-9.0, 0.0]]), speed=1.3),
    ]
    c = OrcaCrowd(walkers, world)
    gap, max_y = np.inf, 0.0
    for _ in range(500):
        c.step(0.02)
        gap = min(gap, np.linalg.norm(c.pos[0] - c.pos[1]) - 0.6)
        max_y = max(max_y, np.abs(c.pos[:, 1]).max())
    assert gap > -1e-3 and max_y < 1.25 - 0.3 + 1e-3
    assert c.pos[0, 0] > 4.0 and c.pos[1, 0] < -4.0


def test_orca_avoids_the_robot():
    world = World.corridor(length=30.0, width=3.0, x0=-10.0)
    c = OrcaCrowd([Walker(np.array([4.0, 0.0]), np.array([[-9.0, 0.0]]), speed=1.2)], world)
    gap = np.inf
    for k in range(300):
        rp = np.array([0.02 * k * 0.5, 0.0])
        c.step(0.02, robot_pos=rp, robot_vel=np.array([0.5, 0.0]), robot_radius=0.5)
        gap = min(gap, np.linalg.norm(c.pos[0] - rp) - 0.8)
    assert gap > -0.02  # the person yields


def test_orca_people_keep_room_from_a_robot_that_holds():
    """A person overtaking a robot that holds on their line keeps `robot_clearance` from it
    (at 0, ORCA's half-responsibility lets them end up touching it: a contact)."""
    from xrdt.sim.orca import OrcaParams

    world = World.corridor(length=30.0, width=4.0, x0=-10.0)
    rp = np.array([0.0, 0.05])
    gaps = {}
    for clearance in (0.0, 0.1):
        w = Walker(np.array([-5.0, 0.0]), np.array([[0.3, 0.0], [9.0, 0.0]]), speed=1.2)
        c = OrcaCrowd([w], world, params=OrcaParams(robot_clearance=clearance))
        gap = np.inf
        for _ in range(600):
            c.step(0.02, robot_pos=rp, robot_vel=np.zeros(2), robot_radius=0.5)
            gap = min(gap, np.linalg.norm(c.pos[0] - rp) - 0.8)
        gaps[clearance] = gap
    assert gaps[0.1] > 0.05
    assert gaps[0.0] < gaps[0.1]
