"""Risk evaluators against exact values and a 10⁶-sample Monte Carlo reference."""

import math

import numpy as np
import pytest
import torch
from scipy import integrate

from xrdt.experiments.encounters import oncoming_encounter
from xrdt.planning import HAMPPI, MPPIConfig
from xrdt.planning.risk import (
    AnalyticRisk,
    DensityMCRisk,
    MonteCarloRisk,
    _cov_factor,
    disc_probability_reference,
    gaussian_disc_probability,
    isotropic_collision_probability,
    make_risk_evaluator,
    monte_carlo_reference,
)

R = 0.8  # robot 0.5 + human 0.3
SIGMA = 0.05


def _random_covs(n: int, rng: np.random.Generator, max_ratio: float = 10.0) -> np.ndarray:
    ang = rng.uniform(0, np.pi, n)
    major = rng.uniform(0.05, 1.2, n)
    minor = major / rng.uniform(1.0, max_ratio, n)
    rot = np.stack(
        [np.stack([np.cos(ang), -np.sin(ang)], -1), np.stack([np.sin(ang), np.cos(ang)], -1)], -2
    )
    d = np.zeros((n, 2, 2))
    d[:, 0, 0], d[:, 1, 1] = major**2, minor**2
    return rot @ d @ np.swapaxes(rot, -1, -2)


def _disc_integral(c: np.ndarray, cov: np.ndarray, r: float) -> float:
    """Independent reference: the Gaussian density integrated over the disc in polar coordinates."""
    inv = np.linalg.inv(cov)
    norm = 1.0 / (2 * np.pi * math.sqrt(np.linalg.det(cov)))

    def f(rho: float, psi: float) -> float:
        x = c + rho * np.array([math.cos(psi), math.sin(psi)])
        return norm * math.exp(-0.5 * x @ inv @ x) * rho

    val, _ = integrate.dblquad(f, 0, 2 * np.pi, 0, r, epsabs=1e-9, epsrel=1e-9)
    return val


def test_isotropic_table_matches_noncentral_chi2():
    rng = np.random.default_rng(0)
    d = rng.uniform(0, 4, 5000)
    s = np.exp(rng.uniform(np.log(0.01), np.log(3.0), 5000))
    exact = isotropic_collision_probability(d, s, R)
    ev = AnalyticRisk()
    got = ev._iso_probability(torch.tensor(d), torch.tensor(s), R).numpy()
    assert np.abs(got - exact).max() < 1e-4


def test_critical_distance_gives_exact_decisions():
    rng = np.random.default_rng(1)
    d = rng.uniform(0, 4, 20000)
    s = np.exp(rng.uniform(np.log(0.005), np.log(3.0), 20000))
    exact = isotropic_collision_probability(d, s, R)
    ev = AnalyticRisk()
    dstar = ev.critical_distance(torch.tensor(s), R, SIGMA).numpy()
    ours = d < dstar
    truth = exact > SIGMA
    ambiguous = np.abs(exact - SIGMA) < 1e-6
    assert np.all(ours[~ambiguous] == truth[~ambiguous])


def test_anisotropic_quadrature_against_adaptive_integration():
    rng = np.random.default_rng(2)
    covs = _random_covs(40, rng)
    rel = rng.uniform(-2.0, 2.0, (40, 2))
    got = gaussian_disc_probability(torch.tensor(rel), torch.tensor(covs), R).numpy()
    ref = np.array([_disc_integral(rel[i], covs[i], R) for i in range(40)])
    assert np.abs(got - ref).max() < 1e-4


def _rot(t: float) -> np.ndarray:
    return np.array([[math.cos(t), -math.sin(t)], [math.sin(t), math.cos(t)]])


def _hard_covs(n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Very anisotropic to near-singular Σ (std ratio 1 to 1e5, variance ratio to 1e-10) and
    offsets, a fifth of them at d = 0."""
    ang = rng.uniform(0, np.pi, n)
    major = rng.uniform(0.02, 1.5, n)
    minor = major / 10 ** rng.uniform(0, 5, n)
    covs = np.stack(
        [
            _rot(t) @ np.diag([M * M, m * m]) @ _rot(t).T
            for t, M, m in zip(ang, major, minor, strict=True)
        ]
    )
    d = rng.uniform(0, 2.5, n)
    d[: n // 5] = 0.0
    ph = rng.uniform(0, 2 * np.pi, n)
    return np.stack([d * np.cos(ph), d * np.sin(ph)], -1), covs


def test_reference_agrees_with_polar_integration_and_monte_carlo():
    rng = np.random.default_rng(12)
    covs = _random_covs(10, rng)
    rel = rng.uniform(-1.5, 1.5, (10, 2))
    polar = np.array([_disc_integral(rel[i], covs[i], R) for i in range(10)])
    # (dblquad misses a 3e-5 tail of a narrow Gaussian that the 1-D integral resolves.)
    assert np.abs(disc_probability_reference(rel, covs, R) - polar).max() < 1e-4
    S = _rot(0.7) @ np.diag([0.05, 5e-12]) @ _rot(0.7).T
    mc = monte_carlo_reference(torch.tensor([[0.2, 0.1]]), torch.tensor(S[None]), R)
    assert disc_probability_reference([[0.2, 0.1]], S, R)[0] == pytest.approx(
        float(mc[0]), abs=2e-3
    )


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_near_singular_covariance_is_a_near_certain_collision_in_both_dtypes(dtype):
    """Σ = R(0.7)·diag(0.05, 5e-12)·Rᵀ at (0.2, 0.1): P ≈ 0.995 (float32 used to give 0.005)."""
    S = _rot(0.7) @ np.diag([0.05, 5e-12]) @ _rot(0.7).T
    exact = disc_probability_reference([[0.2, 0.1]], S, R)[0]
    assert exact == pytest.approx(0.9953, abs=1e-4)
    pos = torch.tensor([[[0.2, 0.1]]], dtype=dtype)
    res = AnalyticRisk().evaluate(
        pos, torch.zeros(1, 1, 2, dtype=dtype), torch.tensor(S[None, None], dtype=dtype), R, SIGMA
    )
    assert float(res.probability[0, 0, 0]) == pytest.approx(exact, abs=1e-4)
    assert bool(res.violation[0, 0, 0])


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_quadrature_error_bound_holds_at_zero_distance(dtype):
    """diag(0.5, 0.01) at d = 0: exact 0.7383 (the 3-piece rule gave 0.685)."""
    S = np.diag([0.5, 0.01])
    exact = disc_probability_reference([[0.0, 0.0]], S, R)[0]
    got = gaussian_disc_probability(
        torch.zeros(1, 2, dtype=dtype), torch.tensor(S[None], dtype=dtype), R
    )
    assert exact == pytest.approx(0.7383, abs=1e-4)
    assert float(got[0]) == pytest.approx(exact, abs=1e-4)


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_analytic_risk_on_very_anisotropic_and_near_singular_covariances(dtype):
    rng = np.random.default_rng(11)
    rel, covs = _hard_covs(400, rng)
    ref = disc_probability_reference(rel, covs, R)
    positions = torch.tensor(rel[None], dtype=dtype)
    mean = torch.zeros(1, len(rel), 2, dtype=dtype)
    res = AnalyticRisk().evaluate(positions, mean, torch.tensor(covs[None], dtype=dtype), R, SIGMA)
    got = res.probability[0, :, 0].double().numpy()
    assert np.abs(got - ref).max() < 1e-4
    clear = np.abs(ref - SIGMA) > 1e-4
    assert np.all(res.violation[0, :, 0].numpy()[clear] == (ref > SIGMA)[clear])
    dec = AnalyticRisk().evaluate(
        positions, mean, torch.tensor(covs[None], dtype=dtype), R, SIGMA, need_probability=False
    )
    assert np.all(dec.violation[0, :, 0].numpy()[clear] == (ref > SIGMA)[clear])


def test_anisotropic_quadrature_reduces_to_isotropic():
    rng = np.random.default_rng(3)
    s = rng.uniform(0.05, 2.0, 200)
    rel = rng.uniform(-3, 3, (200, 2))
    cov = (s**2)[:, None, None] * np.eye(2)
    got = gaussian_disc_probability(torch.tensor(rel), torch.tensor(cov), R).numpy()
    exact = isotropic_collision_probability(np.linalg.norm(rel, axis=1), s, R)
    assert np.abs(got - exact).max() < 1e-5


def _triples(rng: np.random.Generator, n: int, anisotropic: bool):
    """n (K=1 rollout, N=n steps, H=1 person) cases near a person's mean."""
    covs = (
        _random_covs(n, rng)
        if anisotropic
        else (rng.uniform(0.05, 1.0, n) ** 2)[:, None, None] * np.eye(2)
    )
    rel = rng.uniform(-2.5, 2.5, (n, 2))
    positions = torch.tensor(rel[None], dtype=torch.float64)  # (1, n, 2), person at the origin
    mean = torch.zeros(1, n, 2, dtype=torch.float64)
    cov = torch.tensor(covs[None], dtype=torch.float64)
    return positions, mean, cov, torch.tensor(rel), torch.tensor(covs)


@pytest.mark.parametrize("anisotropic", [False, True])
def test_evaluator_probability_against_million_sample_mc(anisotropic):
    """The analytic evaluator and 10⁵-sample Monte Carlo against one 10⁶-sample reference."""
    rng = np.random.default_rng(4)
    positions, mean, cov, rel, covs = _triples(rng, 120, anisotropic)
    ref = monte_carlo_reference(rel, covs, R).numpy()
    for evaluator in (
        AnalyticRisk(),
        MonteCarloRisk(100_000, generator=torch.Generator().manual_seed(0)),
    ):
        res = evaluator.evaluate(positions, mean, cov, R, SIGMA)
        got = res.probability[0, :, 0].numpy()
        assert np.abs(got - ref).max() <= 0.01, evaluator.name
        # Decisions agree wherever the reference is clear of σ by more than its sampling error.
        clear = np.abs(ref - SIGMA) > 3e-3
        decided = res.violation[0, :, 0].numpy()[clear]
        assert np.all(decided == (ref > SIGMA)[clear]), evaluator.name


def test_density_mc_against_million_sample_mc():
    rng = np.random.default_rng(5)
    n = 60
    rel = rng.uniform(-1.5, 1.5, (n, 2))
    covs = _random_covs(n, rng, max_ratio=3.0)
    # One step per case so that each case's box is its own rollout.
    positions = torch.tensor(rel[:, None, :])  # (K=n, N=1, 2)
    ev = DensityMCRisk(400_000, generator=torch.Generator().manual_seed(1))
    got = np.empty(n)
    for i in range(n):
        cases = positions[i : i + 1]
        # A box of 3 m around the rollout, as the spread of K rollouts would give.
        spread = cases + torch.tensor([[[1.5, 1.5]], [[-1.5, -1.5]]], dtype=torch.float64)
        both = torch.cat([cases, spread])
        res = ev.evaluate(
            both,
            torch.zeros(1, 1, 2, dtype=torch.float64),
            torch.tensor(covs[i])[None, None],
            R,
            SIGMA,
        )
        got[i] = float(res.probability[0, 0, 0])
    ref = monte_carlo_reference(torch.tensor(rel), torch.tensor(covs), R).numpy()
    assert np.abs(got - ref).max() <= 0.01


def test_mc_pruning_and_chunking_change_nothing():
    rng = np.random.default_rng(6)
    K, N, H, M = 64, 8, 2, 500
    positions = torch.tensor(rng.uniform(-4, 4, (K, N, 2)), dtype=torch.float64)
    mean = torch.tensor(rng.uniform(-1, 1, (H, N, 2)), dtype=torch.float64)
    cov = torch.tensor(_random_covs(H * N, rng).reshape(H, N, 2, 2))
    a = MonteCarloRisk(M, generator=torch.Generator().manual_seed(7)).evaluate(
        positions, mean, cov, R, SIGMA
    )
    b = MonteCarloRisk(M, generator=torch.Generator().manual_seed(7), chunk_elements=M).evaluate(
        positions, mean, cov, R, SIGMA
    )
    # Brute force with the same residual samples, no pruning.
    z = torch.randn(N, H, M, 2, dtype=torch.float64, generator=torch.Generator().manual_seed(7))
    e = torch.einsum("nhij,nhmj->nhmi", _cov_factor(cov).permute(1, 0, 2, 3), z)
    rel = positions[:, :, None, None, :] - mean.permute(1, 0, 2)[None, :, :, None, :] - e[None]
    brute = ((rel * rel).sum(-1) < R * R).to(torch.float64).mean(-1)
    assert torch.equal(a.probability, b.probability)
    assert torch.allclose(a.probability, brute, atol=1e-12)


def test_decisions_agree_with_reference_on_planner_rollouts():
    """≥ 99% of (rollout, step, person) decisions match a 10⁶-sample Monte Carlo on the rollouts
    HA-MPPI samples in the two-person oncoming encounter (a uniform random subset of 300
    triples), for each evaluator (one test: the reference is most of the cost). MonteCarloRisk
    at the paper's N_mc = 1000 does not reach 99% (binomial noise at σ = 0.05;
    benchmarks/planner.py reports its agreement); it is tested here at N_mc = 20 000."""
    enc = oncoming_encounter(2)
    planner = HAMPPI(MPPIConfig(num_samples=256), world=enc.world, seed=0)
    for _ in range(3):
        planner.step(enc.state, enc.goal, enc.prediction)
    rollouts = planner.sample_rollouts(enc.state, 256)[:, 1:, :2].to(torch.float64)
    mean = torch.as_tensor(enc.prediction.mean, dtype=torch.float64)
    cov = torch.as_tensor(enc.prediction.cov, dtype=torch.float64)
    K, H, N = rollouts.shape[0], mean.shape[0], mean.shape[1]
    idx = np.random.default_rng(8).choice(K * N * H, 300, replace=False)
    k, n, h = np.unravel_index(idx, (K, N, H))
    ref = monte_carlo_reference(rollouts[k, n] - mean[h, n], cov[h, n], R).numpy()
    agree = {}
    for name, samples in (("analytic", 0), ("mc", 20_000), ("density", 20_000)):
        ev = make_risk_evaluator(
            name,
            mc_samples=samples,
            density_samples=samples,
            generator=torch.Generator().manual_seed(3),
        )
        res = ev.evaluate(rollouts, mean, cov, R, SIGMA)
        assert res.violation.shape == (K, N, H)
        agree[name] = float((res.violation[k, n, h].numpy() == (ref > SIGMA)).mean())
    assert min(agree.values()) >= 0.99, agree


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_decision_path_changes_no_decision(dtype):
    """The decision-only path (the tabulated critical region, the quadrature inside its band)
    decides exactly as the quadrature everywhere, on 2·10⁵ rollout-step-person triples with
    covariances from isotropic to near-singular (the quadrature's decisions come from the
    probability path)."""
    rng = np.random.default_rng(5)
    K, N, H = 500, 20, 20
    pos = torch.as_tensor(rng.uniform(-3, 3, (K, N, 2)), dtype=dtype)
    mean = torch.as_tensor(rng.uniform(-1, 1, (H, N, 2)), dtype=dtype)
    major = 10 ** rng.uniform(-1.5, 0, (H, N))
    minor = major / 10 ** rng.uniform(0, 3, (H, N))
    ang = rng.uniform(0, np.pi, (H, N))
    rot = np.stack(
        [np.stack([np.cos(ang), -np.sin(ang)], -1), np.stack([np.sin(ang), np.cos(ang)], -1)], -2
    )
    d = np.zeros((H, N, 2, 2))
    d[..., 0, 0], d[..., 1, 1] = major**2, minor**2
    cov = torch.as_tensor(rot @ d @ np.swapaxes(rot, -1, -2), dtype=dtype)
    ev = AnalyticRisk()
    fast = ev.evaluate(pos, mean, cov, R, SIGMA, need_probability=False)
    full = ev.evaluate(pos, mean, cov, R, SIGMA, need_probability=True)
    assert full.probability is not None
    near = ((full.probability - SIGMA).abs() < 0.05).sum()
    assert near > 1000  # the test set reaches the threshold
    assert torch.equal(fast.violation, full.violation)


def test_unknown_evaluator_is_a_clear_error():
    with pytest.raises(ValueError, match="unknown risk evaluator"):
        make_risk_evaluator("quantum")


def test_no_people_and_deterministic_predictions():
    positions = torch.zeros(4, 5, 2)
    for ev in (AnalyticRisk(), MonteCarloRisk(100), DensityMCRisk(1000)):
        res = ev.evaluate(positions, torch.zeros(0, 5, 2), torch.zeros(0, 5, 2, 2), R, SIGMA)
        assert res.violation.shape == (4, 5, 0)
    mean = torch.tensor([[[0.5, 0.0]] * 5])
    res = AnalyticRisk().evaluate(positions, mean, None, R, SIGMA)
    assert bool(res.violation.all())  # 0.5 m < r with certainty
