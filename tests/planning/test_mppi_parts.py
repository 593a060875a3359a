import numpy as np
import pytest
import torch
from scipy.signal import savgol_filter

from xrdt.planning import SavitzkyGolay, importance_weights


def test_weights_sum_to_one_and_prefer_low_cost():
    c = torch.tensor([3.0, 1.0, 2.0, 10.0])
    w = importance_weights(c, 1.0)
    assert float(w.sum()) == pytest.approx(1.0)
    assert int(w.argmax()) == 1
    expected = torch.exp(-(c - 1.0)) / torch.exp(-(c - 1.0)).sum()
    assert torch.allclose(w, expected)


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_weights_stable_at_huge_costs(dtype):
    c = torch.tensor([1e12, 1e12 + 1e6, 2e12, 1e12 + 5e5], dtype=dtype)
    w = importance_weights(c, 1.0)
    assert torch.isfinite(w).all()
    assert float(w.sum()) == pytest.approx(1.0)
    assert float(w[0]) == pytest.approx(1.0)


def test_weights_handle_nan_and_inf():
    w = importance_weights(torch.tensor([float("nan"), 2.0, float("inf"), 1.0]), 0.5)
    assert torch.isfinite(w).all() and float(w.sum()) == pytest.approx(1.0)
    assert float(w[0]) == 0.0 and float(w[2]) == 0.0
    u = importance_weights(torch.tensor([float("inf")] * 3), 1.0)
    assert torch.allclose(u, torch.full((3,), 1 / 3))


@pytest.mark.parametrize("window,order", [(9, 2), (7, 3), (5, 1)])
def test_savgol_matches_scipy_with_executed_history(window, order):
    rng = np.random.default_rng(0)
    seq = rng.normal(size=(40, 2))
    half = window // 2
    history = rng.normal(size=(half, 2))
    sg = SavitzkyGolay(window, order)
    ours = sg(torch.tensor(seq), torch.tensor(history)).numpy()
    # Front padded by the real executed controls, back by repeating the last element ("nearest").
    ref = savgol_filter(np.concatenate([history, seq]), window, order, mode="nearest", axis=0)
    np.testing.assert_allclose(ours, ref[half:], atol=1e-12)


def test_savgol_preserves_quadratics():
    t = np.arange(40, dtype=float)
    seq = np.stack([0.01 * t**2, 0.5 - 0.02 * t], -1)
    hist = np.stack([0.01 * (t[:4] - 4) ** 2, 0.5 - 0.02 * (t[:4] - 4)], -1)
    out = SavitzkyGolay(9, 2)(torch.tensor(seq), torch.tensor(hist)).numpy()
    np.testing.assert_allclose(out[:36], seq[:36], atol=1e-12)  # away from the repeated tail


def _sampled_controls(cfg):
    """The controls of every sample of one planner step from a decelerating left arc."""
    import xrdt.planning.mppi as mppi
    from xrdt.planning import MPPIConfig, VanillaMPPI

    planner = VanillaMPPI(MPPIConfig(num_samples=64, sg_window=0, **cfg), seed=0)
    N = planner.config.horizon
    v = torch.linspace(1.0, 0.0, N, dtype=planner.dtype).clamp_min(0.0)
    planner.U = torch.stack((v, torch.full_like(v, 0.2)), dim=-1)
    planner.last_control = planner.U[0].clone()
    seen = []
    real = mppi.total_cost

    def spy(terms, batch):
        seen.append(batch.controls.clone())
        return real(terms, batch)

    mppi.total_cost = spy
    try:
        planner.step(torch.zeros(3), torch.tensor([10.0, 0.0]))
    finally:
        mppi.total_cost = real
    return planner.U.new_tensor(planner.robot.limits.v_max), v, seen[0]


def test_steering_samples_keep_the_nominal_speeds_on_a_bent_path():
    v_max, v, applied = _sampled_controls({"steer_offsets": (0.05, 0.4)})
    for c in (0.05, -0.05, 0.4, -0.4):
        want = torch.stack((v, 0.2 + c * v / v_max), dim=-1)
        assert any(torch.allclose(row, want, atol=1e-6) for row in applied), c
    _, _, applied = _sampled_controls({"steer_offsets": ()})
    want = torch.stack((v, 0.2 + 0.05 * v / v_max), dim=-1)
    assert not any(torch.allclose(row, want, atol=1e-6) for row in applied)


def test_a_steering_offset_must_be_a_positive_yaw_rate():
    from xrdt.planning import MPPIConfig

    for bad in ((0.1, -0.2), (0.0,)):
        with pytest.raises(ValueError, match="steer_offsets"):
            MPPIConfig(steer_offsets=bad)
