"""The costs that make the robot wait like a robot (issue 12): keep right, do not reverse to the
goal, do not spin away from it, and a passively safe chance constraint."""

import math

import numpy as np
import pytest
import torch

from xrdt.geometry import SDFGrid, World
from xrdt.planning import HAMPPI, MPPIConfig
from xrdt.planning.costs import RolloutBatch
from xrdt.planning.costs.base import CostContext
from xrdt.planning.costs.lane import KeepRightCost, LaneParams
from xrdt.planning.costs.pedestrian import PedestrianParams, PedestrianProximityCost
from xrdt.planning.costs.preference import PreferenceCost, PreferenceParams
from xrdt.robot import Unicycle
from xrdt.types import Prediction

DT = 0.1


def _batch(states, controls, goal=(10.0, 0.0), mean=None, cov=None):
    states = torch.as_tensor(np.asarray(states), dtype=torch.float64)
    controls = torch.as_tensor(np.asarray(controls), dtype=torch.float64)
    mean = torch.zeros(0, controls.shape[1], 2, dtype=torch.float64) if mean is None else mean
    return RolloutBatch(
        states,
        controls,
        torch.zeros(2, dtype=torch.float64),
        torch.tensor([*goal, float("nan")], dtype=torch.float64),
        mean,
        cov,
        DT,
    )


def _still(x, y, yaw, steps=5):
    """(1, steps + 1, 3) states holding at (x, y, yaw), (1, steps, 2) zero controls."""
    s = np.tile([x, y, yaw], (1, steps + 1, 1))
    return s, np.zeros((1, steps, 2))


def _ctx(world):
    return CostContext(SDFGrid(world, 0.02, dtype=torch.float64), 0.5, 0.8)


def _coming(steps=5, x0=6.0):
    """One person predicted to walk towards the origin along the corridor, (1, steps, 2)."""
    t = torch.arange(1, steps + 1, dtype=torch.float64) * 0.1
    return torch.stack((x0 - 1.3 * t * 10, torch.full_like(t, 0.5)), dim=-1)[None]


def test_keep_right_prefers_the_right_of_a_corridor_when_someone_comes():
    ctx = _ctx(World.corridor(length=20.0, width=2.5, x0=-2.0))
    lane = KeepRightCost(LaneParams(), ctx)
    m = _coming()

    def cost(x, y, yaw, mean=m):
        out = lane.stage(_batch(*_still(x, y, yaw), mean=mean))
        return 0.0 if out is None else float(out.sum())

    costs = {y: cost(2.0, y, 0.0) for y in (0.5, 0.0, -0.5)}
    assert costs[-0.5] < costs[0.0] < costs[0.5]
    # Facing the wall points the robot's right along the corridor, at free space: charged.
    assert cost(2.0, -0.5, -math.pi / 2) > costs[-0.5]
    # Nobody, or nobody coming closer (a person standing about): the shortest way, no lane.
    assert cost(2.0, 0.5, 0.0, mean=torch.zeros(0, 5, 2, dtype=torch.float64)) == 0.0
    standing = torch.tensor([[[6.0, 0.5]] * 5], dtype=torch.float64)
    assert cost(2.0, 0.5, 0.0, mean=standing) == 0.0
    # Someone crossing 2 m ahead comes barely closer but counts (cut behind them, the robot
    # drove into a T junction's mouth); someone walking away, being overtaken, does not.
    t = torch.arange(1, 6, dtype=torch.float64) * 0.1
    crossing = torch.stack((torch.full_like(t, 4.0), 0.8 - 1.1 * t), dim=-1)[None]
    assert cost(2.0, 0.5, 0.0, mean=crossing) > costs[-0.5]
    away = torch.stack((3.5 + 1.0 * t, torch.full_like(t, 0.5)), dim=-1)[None]
    assert cost(2.0, 0.5, 0.0, mean=away) == 0.0
    with pytest.raises(ValueError, match="cross"):
        LaneParams(cross=0.0)
    # Open space: the same cost wherever the robot is (the reach caps it).
    room = KeepRightCost(LaneParams(), _ctx(World.corridor(length=40.0, width=20.0, x0=-20.0)))
    flat = [float(room.stage(_batch(*_still(-5.0, y, 0.0), mean=m)).sum()) for y in (-1, 0, 1)]
    assert max(flat) - min(flat) < 1e-9
    # It fades near the goal, so that a goal off the lane is reached.
    assert cost(9.5, 0.0, 0.0) < 0.25 * costs[0.0]
    # Off while the goal is a waiting pose in front of a passage (planning/passages.py).
    waiting = _batch(*_still(2.0, 0.5, 0.0), mean=m)
    waiting.waiting = True
    assert lane.stage(waiting) is None


def test_reversing_costs_and_turning_back_to_the_goal_does_not():
    pref = PreferenceCost(PreferenceParams(heading=0.0, speed=0.0))
    s, _ = _still(0.0, 0.0, 0.0, steps=3)
    forward = float(pref.stage(_batch(s, [[[0.5, 0.0]] * 3])).sum())
    backward = float(pref.stage(_batch(s, [[[-0.5, 0.0]] * 3])).sum())
    assert forward == 0.0 and backward == pytest.approx(3 * 2.0 * 0.5)
    # Facing +90° with the goal ahead on +x: turning right (ω < 0) turns back towards it and
    # is free; turning left, away from it, on the spot costs.
    s, _ = _still(0.0, 0.0, math.pi / 2, steps=3)
    back = float(pref.stage(_batch(s, [[[0.0, -1.0]] * 3])).sum())
    away = float(pref.stage(_batch(s, [[[0.0, 1.0]] * 3])).sum())
    assert back == 0.0 and away == pytest.approx(3 * 2.0)
    # At speed turning is driving, not spinning.
    assert float(pref.stage(_batch(s, [[[0.6, 1.0]] * 3])).sum()) == 0.0
    # Heading for a waiting pose in front of a passage, turning away costs `waiting_spin`.
    batch = _batch(s, [[[0.0, 1.0]] * 3])
    batch.waiting = True
    assert float(pref.stage(batch).sum()) == pytest.approx(3 * 10.0)


def _head_on(steps=10):
    """A person predicted to walk straight through a robot holding at the origin."""
    t = torch.arange(1, steps + 1, dtype=torch.float64) * DT
    mean = torch.stack((1.0 - 1.2 * t, torch.zeros_like(t)), dim=-1)[None]  # (1, T, 2)
    cov = 0.01 * torch.eye(2, dtype=torch.float64).expand(1, steps, 2, 2).clone()
    return mean, cov


def test_holding_still_is_passively_safe_and_moving_is_not():
    mean, cov = _head_on()
    hold = _batch(*_still(0.0, 0.0, 0.0, steps=10), mean=mean, cov=cov)
    ped = PedestrianProximityCost(PedestrianParams(), CostContext(None, 0.5, 0.8, rest_speed=0.05))
    assert float(ped.stage(hold).sum()) == 0.0
    active = PedestrianProximityCost(PedestrianParams(), CostContext(None, 0.5, 0.8))
    assert float(active.stage(hold).sum()) > 1000.0
    s = np.array([[[0.05 * k, 0.0, 0.0] for k in range(11)]])
    creep = _batch(s, np.tile([0.5, 0.0], (1, 10, 1)), mean=mean, cov=cov)
    assert float(ped.stage(creep).sum()) > 1000.0

    for passive, violated in ((True, False), (False, True)):
        cfg = MPPIConfig(num_samples=64, horizon=10)
        cfg.risk.passive_safety = passive
        planner = HAMPPI(cfg, seed=0)
        assert planner.chance is not None
        res = planner.chance.evaluate(_batch(*_still(0.0, 0.0, 0.0, steps=10), mean=mean, cov=cov))
        assert bool(res.risk.violation.any()) is violated
        moving = planner.chance.evaluate(creep)
        assert bool(moving.risk.violation.any())


def test_a_robot_that_can_hold_waits_for_a_person_without_fleeing():
    # A person predicted to come straight at a robot already at the side of a 2.5 m corridor:
    # it holds and does not turn. (Without passive safety it backs off 0.6 m in these 1.5 s.)
    world = World.corridor(length=20.0, width=2.5, x0=-2.0)
    cfg = MPPIConfig(num_samples=256)
    planner = HAMPPI(cfg, world=world, seed=0, robot=Unicycle())
    state = np.array([3.0, -0.55, 0.0])
    t = np.arange(1, cfg.horizon + 1) * cfg.dt
    mean = np.stack((5.0 - 1.3 * t, np.full_like(t, -0.3)), axis=-1)[None]
    cov = np.tile(0.05 * np.eye(2), (1, cfg.horizon, 1, 1))
    pred = Prediction(mean=mean, cov=cov)
    for _ in range(15):
        plan = planner.step(state, [15.0, 0.0], pred)
        u = torch.as_tensor(plan.control, dtype=torch.float64)[None, None]
        state = planner.robot.rollout(torch.as_tensor(state), u, cfg.dt)[0, -1].numpy()
    assert abs(state[2]) < math.pi / 8  # still facing along the corridor
    assert np.hypot(state[0] - 3.0, state[1] + 0.55) < 0.2  # held


def _room_ctx(polygons):
    world = World(polygons=[np.asarray(p, dtype=float) for p in polygons])
    return CostContext(SDFGrid(world, 0.02, dtype=torch.float64), 0.5, 0.8, world=world)


def _lane_cost(lane, x, y, yaw, goal, mean):
    out = lane.stage(_batch(*_still(x, y, yaw), goal=goal, mean=mean))
    return 0.0 if out is None else float(out.sum())


def test_the_lane_is_a_corridors_and_not_a_rooms():
    # In a corridor (its walls along the way) the world changes nothing: the same costs.
    corridor = World.corridor(length=20.0, width=2.5, x0=-2.0)
    plain = KeepRightCost(LaneParams(), _ctx(corridor))
    sdf = SDFGrid(corridor, 0.02, dtype=torch.float64)
    gated = KeepRightCost(LaneParams(), CostContext(sdf, 0.5, 0.8, world=corridor))
    m = _coming()
    for y, yaw in ((0.5, 0.0), (0.0, 0.0), (-0.5, 0.0), (-0.5, -math.pi / 2), (0.6, 0.3)):
        c = _lane_cost(gated, 2.0, y, yaw, (10.0, 0.0), m)
        assert c == pytest.approx(_lane_cost(plain, 2.0, y, yaw, (10.0, 0.0), m)) and c > 0.0
    # A side corridor's 3 m mouth on the left (a T junction) does not end the corridor.
    tee = [
        [[-2.0, -1.45], [20.0, -1.45], [20.0, -1.25], [-2.0, -1.25]],
        [[-2.0, 1.25], [6.0, 1.25], [6.0, 1.45], [-2.0, 1.45]],
        [[9.0, 1.25], [20.0, 1.25], [20.0, 1.45], [9.0, 1.45]],
    ]
    person = torch.stack((torch.linspace(13.0, 12.0, 5), torch.full((5,), 0.5)), -1)[None]
    person = person.to(torch.float64)
    assert (
        _lane_cost(KeepRightCost(LaneParams(), _room_ctx(tee)), 7.5, -0.5, 0.0, (16.0, 0.0), person)
        > 0
    )
    # An 8 m x 6 m room with a wall behind the robot (the entrance's) and the goal across the
    # room: facing along that wall puts it on the robot's right, which the lane used to reward
    # (the robot turned towards it, issue 12). No corridor there: no lane.
    room = [
        [[-0.2, -3.2], [8.2, -3.2], [8.2, -3.0], [-0.2, -3.0]],
        [[-0.2, 3.0], [8.2, 3.0], [8.2, 3.2], [-0.2, 3.2]],
        [[8.0, -3.0], [8.2, -3.0], [8.2, 3.0], [8.0, 3.0]],
        [[-0.2, -3.0], [0.0, -3.0], [0.0, 3.0], [-0.2, 3.0]],
    ]
    lane = KeepRightCost(LaneParams(), _room_ctx(room))
    person = torch.stack((torch.linspace(6.0, 5.0, 5), torch.full((5,), -1.0)), -1)[None]
    person = person.to(torch.float64)
    for yaw in (-math.pi / 2, 0.0):
        assert _lane_cost(lane, 1.0, -0.5, yaw, (7.0, -0.5), person) == 0.0
    # Along the room's south wall the wall runs along the way, but the room is 6 m wide: no
    # corridor either. Between that wall and a table 2.4 m from it, there is one.
    assert _lane_cost(lane, 3.0, -2.3, 0.0, (7.0, -2.3), person) == 0.0
    table = [*room, [[1.0, -0.6], [6.0, -0.6], [6.0, 0.4], [1.0, 0.4]]]
    at_table = KeepRightCost(LaneParams(), _room_ctx(table))
    assert _lane_cost(at_table, 3.0, -1.5, 0.0, (7.0, -1.5), person) > 0.0
    # along = 90°: no corridor test, the lane counts everywhere as before.
    anywhere = KeepRightCost(LaneParams(along=90.0), _room_ctx(room))
    assert _lane_cost(anywhere, 1.0, -0.5, -math.pi / 2, (7.0, -0.5), person) > 0.0
    with pytest.raises(ValueError):
        LaneParams(along=120.0)
    with pytest.raises(ValueError):
        LaneParams(width=0.0)
    with pytest.raises(ValueError, match="span"):
        LaneParams(span=-1.0)
    with pytest.raises(ValueError, match="passive_retreat"):
        MPPIConfig().risk.model_validate({"passive_retreat": "sometimes"})


def test_leaving_a_person_it_is_already_too_close_to_is_no_violation():
    # A person standing 0.82 m ahead of the robot (the collision distance is 0.8 m): holding
    # violates nothing (passive safety), and every moving step violates the constraint at once,
    # whichever way it goes, unless the robot moves away from them (`risk.passive_retreat`):
    # otherwise a robot next to a person who waits for it can never leave (the room's door).
    # A person predicted inside the collision distance (0.78 m) is one avoidance has not kept
    # away: with `passive_retreat` holding violates for them too, and only moving away does not
    # (the room, seed 9: a person brushed past the robot at rest at 0.80–0.83 m and touched it).
    steps = 10
    mean = torch.tensor([[[0.82, 0.0]] * steps], dtype=torch.float64)
    cov = 0.0025 * torch.eye(2, dtype=torch.float64).expand(1, steps, 2, 2).clone()
    away = np.array([[[-0.05 * k, 0.0, math.pi] for k in range(steps + 1)]])
    towards = np.array([[[0.02 * k, 0.0, 0.0] for k in range(steps + 1)]])
    aside = np.array([[[0.0, -0.05 * k, -math.pi / 2] for k in range(steps + 1)]])
    go = np.tile([0.5, 0.0], (1, steps, 1))
    for retreat in (True, False):
        cfg = MPPIConfig(num_samples=64, horizon=steps)
        cfg.risk.passive_retreat = retreat
        chance = HAMPPI(cfg, seed=0).chance
        assert chance is not None

        def violated(states, controls, chance=chance):
            res = chance.evaluate(_batch(states, controls, mean=mean, cov=cov))
            return bool(res.risk.violation.any())

        assert not violated(*_still(0.0, 0.0, 0.0, steps=steps))
        assert violated(towards, np.tile([0.2, 0.0], (1, steps, 1)))
        assert violated(away, go) is not retreat
        assert violated(aside, go) is not retreat  # sideways is not towards them either
    touching = torch.tensor([[[0.78, 0.0]] * steps], dtype=torch.float64)
    for retreat in (True, False):
        cfg = MPPIConfig(num_samples=64, horizon=steps)
        cfg.risk.passive_retreat = retreat
        chance = HAMPPI(cfg, seed=0).chance
        assert chance is not None
        hold = chance.evaluate(_batch(*_still(0.0, 0.0, 0.0, steps=steps), mean=touching, cov=cov))
        assert bool(hold.risk.violation.any()) is retreat
        leave = chance.evaluate(_batch(away, go, mean=touching, cov=cov))
        assert bool(leave.risk.violation.any()) is not retreat
    # A person 2 m away is not one the robot is too close to: driving at them violates.
    far = torch.tensor([[[2.0 - 0.12 * k, 0.0] for k in range(1, steps + 1)]], dtype=torch.float64)
    cfg = MPPIConfig(num_samples=64, horizon=steps)
    chance = HAMPPI(cfg, seed=0).chance
    assert chance is not None
    fast = np.array([[[0.1 * k, 0.0, 0.0] for k in range(steps + 1)]])
    res = chance.evaluate(_batch(fast, np.tile([1.0, 0.0], (1, steps, 1)), mean=far, cov=cov))
    assert bool(res.risk.violation.any())
