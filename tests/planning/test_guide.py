"""The guide samples: controls that follow the shortest free path (planning/guide.py)."""

import numpy as np
import pytest
import torch
from pydantic import ValidationError

from xrdt.geometry import World, geodesic_field
from xrdt.planning import HAMPPI, MPPIConfig
from xrdt.planning.guide import follow_field
from xrdt.robot import HUSKY, Unicycle

# A table between the start and the goal, in a closed 8 m x 6 m room.
TABLE = World.box((4.0, 0.0), (1.6, 1.2))
ROOM = World(
    [
        World.box((4.0, -3.1), (8.4, 0.2)),
        World.box((4.0, 3.1), (8.4, 0.2)),
        World.box((-0.1, 0.0), (0.2, 6.0)),
        World.box((8.1, 0.0), (0.2, 6.0)),
        TABLE,
    ]
)
START, GOAL = np.array([1.0, 0.0, 0.0]), np.array([7.0, 0.3])


def _follow(speeds=(1.0, 0.5), delays=None, steps=100):
    field = geodesic_field(ROOM, GOAL, HUSKY.radius)
    return follow_field(
        HUSKY, START, np.zeros(2), field, np.array(speeds), steps, 0.1, delays=delays
    )


def test_a_guide_goes_round_the_table_within_the_limits():
    u = _follow()
    states = Unicycle.rollout(torch.as_tensor(START), torch.as_tensor(u), 0.1).numpy()
    # The fast one arrives (the field is flat at the goal: it stops within a cell or two).
    assert np.linalg.norm(states[0, -1, :2] - GOAL) < 0.3
    # Round the table's near corner, not through it: the field's clearance is the robot's
    # radius, the nearest-cell lookup and the heading lag cost a few centimetres.
    clear = ROOM.sdf(torch.as_tensor(states[..., :2])).numpy()
    assert clear.min() > HUSKY.radius - 0.1, clear.min()
    assert np.abs(states[:, :, 1]).max() > 0.9  # it went round (the table's half-width is 0.6)
    assert (u[..., 0] >= 0).all() and (u[..., 0] <= 1.0 + 1e-9).all()
    assert np.abs(u[..., 1]).max() <= HUSKY.omega_max + 1e-9
    du = np.abs(np.diff(np.concatenate((np.zeros((2, 1, 2)), u), axis=1), axis=1))
    assert du[..., 0].max() <= HUSKY.accel_max * 0.1 + 1e-9
    assert du[..., 1].max() <= HUSKY.alpha_max * 0.1 + 1e-9


def test_a_delayed_guide_holds_and_then_drives_the_same_way():
    u = _follow(speeds=(1.0, 1.0), delays=np.array([0, 10]), steps=40)
    assert (u[1, :10] == 0).all()
    # From rest, holding changes nothing: the same controls, ten steps later.
    np.testing.assert_allclose(u[1, 10:], u[0, :30])


def test_the_planner_adds_guides_only_while_an_obstacle_hides_the_goal():
    planner = HAMPPI(MPPIConfig(num_samples=64), world=ROOM, seed=0)
    rest = torch.zeros(1, 2)
    goal = torch.as_tensor(GOAL, dtype=torch.float32)[None]
    hidden = planner._guides(torch.as_tensor(START, dtype=torch.float32)[None], goal, rest)
    assert len(hidden) == 1 and hidden[0][0] == 0
    assert hidden[0][1].shape == (6, 40, 2)  # 2 speeds x 3 delays
    seen = planner._guides(torch.tensor([[6.0, 1.5, 0.0]]), goal, rest)
    assert seen == []
    off = HAMPPI(MPPIConfig(num_samples=64, guide_samples=0), world=ROOM, seed=0)
    assert off._guide_speeds is None
    open_world = HAMPPI(MPPIConfig(num_samples=64), world=None, seed=0)
    assert open_world._guide_speeds is None


def test_a_negative_guide_delay_is_refused():
    with pytest.raises(ValidationError, match=r"guide_delays\.1"):
        MPPIConfig(guide_delays=(1.0, -0.5))
