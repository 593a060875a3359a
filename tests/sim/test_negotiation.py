"""The passing-side decision (sim/negotiation.py): what a person picks from what they perceive,
when they switch, when they stop, and that both crowd models carry it."""

from pathlib import Path

import numpy as np
import pytest

from xrdt.geometry import World
from xrdt.sim.negotiation import NegotiationParams, PassingSides, _ray_to_walls
from xrdt.sim.pedestrians import _segments

SHORT = str(Path(__file__).parents[1] / "fixtures" / "scenarios" / "short_corridor.yaml")
E = np.array([[-1.0, 0.0]])  # walking towards -x: the person's right is +y


def _corridor(width: float):
    return _segments(World.corridor(length=30.0, width=width, x0=-10.0))


def _adjust(sides, robot_pos, robot_vel=(0.0, 0.0), plan=None, aware=False, t=0.0, pos=(5.0, 0.0)):
    return sides.adjust(
        t,
        0.02,
        np.array([pos]),
        E.copy(),
        np.array([1.3]),
        np.array([0.3]),
        np.array([True]),
        np.array([aware]),
        np.asarray(robot_pos, float),
        np.asarray(robot_vel, float),
        0.5,
        plan,
        0.1,
    )


def test_an_ambiguous_head_on_encounter_follows_the_measured_right_preference():
    rights = 0
    for seed in range(300):
        s = PassingSides(1, _corridor(6.0), seed)
        e, f = _adjust(s, (2.0, 0.0), (0.5, 0.0))
        rights += s.side[0] == 1
        assert f[0] == 1.0
        if s.side[0] == 1:
            assert e[0, 1] > 0  # bends towards its right (+y)
    assert 0.62 < rights / 300 < 0.78  # right_preference = 0.7


def test_a_clear_robot_side_decides_and_a_distant_or_passed_robot_does_not():
    s = PassingSides(1, _corridor(6.0), 0)
    _adjust(s, (2.0, -0.8), (0.5, 0.0))  # robot coming along the person's left (-y)
    assert s.side[0] == 1
    s = PassingSides(1, _corridor(6.0), 0)
    _adjust(s, (2.0, 2.5), (0.0, 0.0))  # robot far to the side: no conflict, no decision
    assert s.side[0] == 0 and s.decisions[0] == 0
    s = PassingSides(1, _corridor(6.0), 0)
    _adjust(s, (7.0, 0.0), (0.5, 0.0))  # robot behind the person
    assert s.side[0] == 0


def test_with_xr_a_person_reads_the_plan_not_the_current_motion():
    # The robot drives straight at the person now, but its plan swerves to the person's right (+y).
    plan = np.array([[2.0 + 0.05 * k, min(0.9, 0.06 * k), 0.0] for k in range(41)])
    aware = PassingSides(1, _corridor(6.0), 1)
    _adjust(aware, (2.0, 0.0), (0.5, 0.0), plan=plan, aware=True)
    assert aware.side[0] == -1  # keeps left, away from where the robot will be
    lefts = 0
    for seed in range(100):
        blind = PassingSides(1, _corridor(6.0), seed)
        _adjust(blind, (2.0, 0.0), (0.5, 0.0), plan=plan, aware=False)
        lefts += blind.side[0] == -1
    assert lefts < 45  # without XR it is the side preference, mostly right


def test_a_robot_heading_for_the_chosen_side_makes_people_switch():
    p = NegotiationParams(switch_probability=1.0, right_preference=1.0)
    s = PassingSides(1, _corridor(6.0), 0, p)
    _adjust(s, (2.0, 0.0), (0.5, 0.0), t=0.0)
    assert s.side[0] == 1
    # The robot now veers to the person's right (+y), the side they picked.
    _adjust(s, (2.5, 0.6), (0.5, 0.3), t=0.6)
    assert s.side[0] == -1 and s.switches[0] == 1
    assert s.stats()["side_switches"] == 1


def test_with_no_side_free_a_person_slows_then_stops_near_the_robot():
    s = PassingSides(1, _corridor(1.6), 0)  # 1.6 m: the robot (1 m) leaves no room for 0.6 m
    _, far = _adjust(s, (0.0, 0.0), (0.5, 0.0), pos=(4.5, 0.0))
    assert far[0] == pytest.approx(NegotiationParams().slow_factor)
    _, near = _adjust(s, (2.5, 0.0), (0.5, 0.0), pos=(4.5, 0.0), t=0.6)
    assert near[0] == 0.0 and s.stats()["stopped_s"] > 0
    # In the paper's 2.5 m corridor the same person has room on the robot's side.
    s = PassingSides(1, _corridor(2.5), 0)
    _, f = _adjust(s, (2.5, 0.0), (0.5, 0.0), pos=(4.5, 0.0))
    assert f[0] == 1.0 and s.side[0] != 0


def test_rays_hit_the_nearest_wall():
    segs = _corridor(2.0)
    assert _ray_to_walls(np.zeros(2), np.array([0.0, 1.0]), segs) == pytest.approx(1.0)
    assert _ray_to_walls(np.zeros(2), np.array([0.0, 1.0]), np.zeros((0, 2, 2))) == np.inf


@pytest.mark.parametrize("model", ["social_force_negotiating", "orca_negotiating"])
def test_both_negotiating_crowds_report_their_decisions_in_the_trial_row(model):
    from xrdt.experiments.bench import Job, run_job

    row = run_job(Job("ha-mppi", SHORT, 1, 0, model, samples=64))
    assert row["side_decisions"] >= 1
    assert row["side_switches"] >= 0 and row["stopped_s"] >= 0
    plain = run_job(Job("ha-mppi", SHORT, 1, 0, model.removesuffix("_negotiating"), samples=64))
    assert "side_switches" not in plain
