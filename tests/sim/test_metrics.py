import math

import numpy as np
import pytest

from xrdt.sim.metrics import (
    Trajectories,
    episode_metrics,
    jerk,
    path_irregularity,
    spl,
    time_to_collision,
)


def test_straight_run_with_a_parallel_walker():
    t = np.arange(0, 10.01, 0.1)
    robot = np.stack([0.8 * t, 0 * t, 0 * t], -1)  # 8 m at 0.8 m/s
    person = np.stack([10 - 1.25 * t, 0 * t + 1.5], -1)[:, None, :]  # passes 1.5 m to the side
    tr = Trajectories(
        t, robot, person, 0.5, 0.3, np.array([8.0, 0.0]), "goal", np.array([[-2.5, 1.5]])
    )
    m = episode_metrics(tr)
    assert m["robot_duration_s"] == pytest.approx(10.0)
    assert m["robot_speed_mps"] == pytest.approx(0.8)
    assert m["min_distance_m"] == pytest.approx(1.5, abs=1e-3)  # sampled at 10 Hz
    assert m["min_clearance_m"] == pytest.approx(0.7, abs=1e-3)
    assert m["human_speed_mps"] == pytest.approx(1.25, abs=1e-6)
    assert m["human_duration_s"] == pytest.approx(9.8, abs=0.05)  # within 0.3 m of the goal
    assert m["success"] == 1.0 and m["collision"] == 0.0 and m["spl"] == pytest.approx(1.0)
    assert m["path_irregularity_rad"] == pytest.approx(0.0, abs=1e-9)
    assert m["jerk_mps3"] == pytest.approx(0.0, abs=1e-6)
    # Clearance < 1.2 m while |dx| < 1.32 m, closing at 2.05 m/s: 1.29 s of the 10.1 s.
    assert m["intrusion_0.45_share"] == 0.0
    assert m["intrusion_1.2_share"] == pytest.approx(1.29 / 10.1, abs=0.02)
    assert math.isinf(m["min_ttc_s"])  # parallel lines 1.5 m apart never meet at r = 0.8


def test_ttc_head_on():
    # 4 m apart, closing at 2 m/s, radii sum 1 m: contact after 1.5 s.
    assert time_to_collision(np.array([4.0, 0.0]), np.array([-2.0, 0.0]), 1.0) == pytest.approx(1.5)
    assert time_to_collision(np.array([0.5, 0.0]), np.array([1.0, 0.0]), 1.0) == 0.0
    assert math.isinf(time_to_collision(np.array([4.0, 0.0]), np.array([2.0, 0.0]), 1.0))


def test_spl_and_irregularity_and_jerk():
    assert spl(True, 10.0, 12.5) == pytest.approx(0.8)
    assert spl(False, 10.0, 10.0) == 0.0
    # Walking perpendicular to the goal direction: irregularity pi/2.
    xy = np.stack([np.zeros(11), np.linspace(0, 1, 11)], -1)
    assert path_irregularity(xy, np.array([100.0, 0.0])) == pytest.approx(math.pi / 2, abs=0.02)
    # x = t³ has third derivative 6.
    t = np.arange(0, 1.0, 0.01)
    assert jerk(np.stack([t**3, 0 * t], -1), 0.01) == pytest.approx(6.0, rel=1e-6)


def test_outcomes_are_exclusive_and_no_people():
    t = np.arange(0, 2.01, 0.1)
    tr = Trajectories(
        t,
        np.zeros((len(t), 3)),
        np.zeros((len(t), 0, 2)),
        0.5,
        0.3,
        np.array([5.0, 0.0]),
        "timeout",
    )
    m = episode_metrics(tr)
    assert (m["success"], m["collision"], m["timeout"]) == (0.0, 0.0, 1.0)
    assert math.isinf(m["min_distance_m"]) and m["spl"] == 0.0


def test_waiting_turn_tells_holding_from_circling():
    from xrdt.sim.metrics import waiting_sweep, waiting_turn

    dt = 0.1
    t = np.arange(0, 10.0, dt)
    # Drive 2 s, hold 4 s, drive on: no turning while waiting.
    x = np.clip(t, 0, 2) + np.clip(t - 6, 0, None)
    hold = np.stack([x, 0 * t, 0 * t], -1)
    turn, waited = waiting_turn(hold, dt)
    assert turn == pytest.approx(0.0) and 4.0 <= waited <= 6.1  # the hold and 1 m each side
    # The same wait spent driving one 0.3 m-radius loop at 0.5 m/s: 2π of turning.
    loop = hold.copy()
    w = (t >= 2) & (t < 2 + 2 * np.pi * 0.3 / 0.5)
    phase = np.where(w, (t - 2) * 0.5 / 0.3, np.where(t >= 2, 2 * np.pi, 0.0))
    loop[:, 0] = x + 0.3 * np.sin(phase)
    loop[:, 1] = 0.3 * (1 - np.cos(phase))
    loop[:, 2] = phase
    turn, _ = waiting_turn(loop, dt)
    assert turn > 1.5 * np.pi
    assert waiting_sweep(loop, dt) > 1.8 * np.pi
    # Heading jitter while holding adds up in the cumulative turn but sweeps almost nothing.
    jitter = hold.copy()
    jitter[:, 2] = 0.03 * (-1.0) ** np.arange(len(t))
    assert waiting_turn(jitter, dt)[0] > 1.0
    assert waiting_sweep(jitter, dt) == pytest.approx(0.06, abs=1e-9)
    # Turning 90° to face a side and back sweeps 90°.
    face = hold.copy()
    face[:, 2] = np.where((t > 3) & (t < 5), np.pi / 2, 0.0)
    assert waiting_sweep(face, dt) == pytest.approx(np.pi / 2)
    # A straight drive never waits.
    assert waiting_turn(np.stack([t, 0 * t, 0 * t], -1), dt) == (0.0, 0.0)


def test_path_ratio_uses_the_shortest_free_path():
    t = np.arange(0, 10.01, 0.1)
    robot = np.stack([0.8 * t, 0.0 * t, 0 * t], -1)
    tr = Trajectories(t, robot, np.zeros((len(t), 0, 2)), 0.5, 0.3, np.array([8.0, 0.0]), "goal")
    m = episode_metrics(tr, shortest_path=10.0)
    assert m["path_ratio"] == pytest.approx(0.8) and m["spl"] == pytest.approx(1.0)
    m = episode_metrics(tr, shortest_path=4.0)
    assert m["path_ratio"] == pytest.approx(2.0) and m["spl"] == pytest.approx(0.5)
