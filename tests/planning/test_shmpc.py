import numpy as np
import pytest
import torch

from xrdt.geometry import World
from xrdt.planning.shmpc import SHMPC, SHMPCConfig
from xrdt.robot import HUSKY
from xrdt.types import Prediction


def _person_ahead(N=40, x0=4.0, y=0.5, v=-1.0, s0=0.05, growth=0.05):
    t = 0.1 * np.arange(1, N + 1)
    mean = np.stack([x0 + v * t, y + 0 * t], -1)[None]
    cov = ((s0 + growth * t) ** 2)[None, :, None, None] * np.eye(2)
    return Prediction(mean=mean, cov=cov)


def test_scenario_count_from_the_bound():
    cfg = SHMPCConfig(risk=0.05, confidence=1e-3, support=2)
    assert cfg.num_scenarios == int(np.ceil(2 / 0.05 * (np.log(1e3) + 2)))


def test_solves_a_small_case_and_respects_its_constraints():
    world = World.corridor(length=20.0, width=3.5)
    mpc = SHMPC(world=world, seed=0)
    pred = _person_ahead(growth=0.02)
    for _ in range(3):  # a few warm-started solves
        plan = mpc.step(np.zeros(3), np.array([10.0, 0.0]), pred)
    info = plan.info
    assert info["feasible"], info["status"]
    assert info["scenarios"] == mpc.config.num_scenarios
    u = plan.controls.numpy()
    assert u[:, 0].min() >= HUSKY.v_min - 1e-6 and u[:, 0].max() <= HUSKY.v_max + 1e-6
    assert np.abs(u[:, 1]).max() <= HUSKY.omega_max + 1e-6
    traj = plan.trajectory.numpy()
    # Static constraint: the footprint stays inside the corridor (linearised walls are exact here).
    assert np.abs(traj[:, 1]).max() <= 1.75 - 0.5 + 1e-3
    # The plan keeps away from the person's predicted mean by at least r at every stage end.
    mean = np.asarray(pred.mean)[0]
    d = np.linalg.norm(traj[1:, :2] - mean, axis=1)[1::2]
    assert d.min() >= 0.8 - 1e-3
    assert plan.trajectory.shape == (41, 3) and plan.controls.shape == (40, 2)
    assert plan.info["solve_ms"] > 0


def test_brakes_when_infeasible():
    mpc = SHMPC(world=World.corridor(width=2.5), seed=0)
    mpc.last_control = np.array([0.8, 0.3])
    N = 40
    on_top = Prediction(mean=np.zeros((1, N, 2)), cov=np.tile(np.eye(2) * 0.01, (1, N, 1, 1)))
    plan = mpc.step(np.zeros(3), np.array([10.0, 0.0]), on_top)
    assert not plan.info["feasible"]
    lim = HUSKY
    assert float(plan.control[0]) == pytest.approx(0.8 - lim.accel_max * 0.1)
    assert abs(float(plan.control[1])) < 0.3
    assert torch.isfinite(plan.trajectory).all()


def test_bad_input_is_a_clear_error():
    mpc = SHMPC(seed=0)
    with pytest.raises(ValueError, match="state contains NaN"):
        mpc.step([0.0, np.nan, 0.0], [1.0, 0.0])
    with pytest.raises(ValueError, match="multiple of stage_stride"):
        SHMPC(SHMPCConfig(horizon=41))
