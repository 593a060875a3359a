"""The tabulated critical region of the anisotropic chance constraint (critical_region.py)."""

import math

import numpy as np
import pytest
import torch

from xrdt.planning.risk import AnalyticRisk, gaussian_disc_probability
from xrdt.planning.risk.critical_region import (
    TS,
    CriticalRegion,
    _grid,
    _interpolate_ab,
    _interpolate_t,
    _tables,
    exact_q,
)

R = 0.8
SIGMA = 0.05


def _cov(major: np.ndarray, minor: np.ndarray, ang: np.ndarray) -> np.ndarray:
    rot = np.stack(
        [np.stack([np.cos(ang), -np.sin(ang)], -1), np.stack([np.sin(ang), np.cos(ang)], -1)], -2
    )
    d = np.zeros((*major.shape, 2, 2))
    d[..., 0, 0], d[..., 1, 1] = major**2, minor**2
    return rot @ d @ np.swapaxes(rot, -1, -2)


def test_probability_falls_along_every_ray():
    """The premise of the table: P_coll of a Gaussian and a disc is non-increasing along rays
    from the mean (log-concave and even), so {P > σ} is cut once along each ray."""
    rng = np.random.default_rng(0)
    n = 400
    cov = torch.as_tensor(
        _cov(rng.uniform(0.05, 2, n), rng.uniform(0.01, 0.05, n), rng.uniform(0, np.pi, n))
    )
    ray = torch.as_tensor(rng.normal(size=(n, 2)))
    ray = ray / ray.norm(dim=1, keepdim=True)
    steps = torch.linspace(0, 4, 41, dtype=torch.float64)
    p = torch.stack([gaussian_disc_probability(s * ray, cov, R, 16) for s in steps], 1)
    assert bool((p[:, 1:] <= p[:, :-1] + 1e-9).all())


def test_table_error_is_within_its_band_at_fresh_points():
    """At random points the build never saw, the interpolated boundary is within its cell's
    band of the exact root (or of the local model where the region is empty)."""
    la, be, tt = _grid(SIGMA)
    q, band = _tables(SIGMA)
    rng = np.random.default_rng(123)
    n = 600
    cl = rng.uniform(la[0], la[-1], n)
    cb, ct = rng.uniform(0, 1, n), rng.uniform(0, 1, n)
    exact = exact_q(np.exp(cl), cb**2, ct, SIGMA)
    curves = _interpolate_ab(
        torch.as_tensor(q), torch.as_tensor(cl), torch.as_tensor(cb), (la, be, tt)
    )
    approx = _interpolate_t(curves, torch.as_tensor(ct)).numpy()
    ia = np.clip(((cl - la[0]) / (la[1] - la[0])).astype(int), 0, len(la) - 2)
    ib = np.clip((cb * (len(be) - 1)).astype(int), 0, len(be) - 2)
    assert (np.abs(approx - exact) <= band[ia, ib]).all()
    assert q.shape == (TS, len(la), len(be))


def test_roots_are_where_the_probability_crosses_sigma():
    rng = np.random.default_rng(4)
    n = 200
    alpha, beta, t = (
        np.exp(rng.uniform(math.log(0.01), math.log(3), n)),
        rng.uniform(0, 1, n),
        rng.uniform(0, 1, n),
    )
    q = exact_q(alpha, beta, t, SIGMA)
    inside = q > 0
    assert inside.mean() > 0.5
    z = 1.6448536269514722
    a, b = alpha[inside], beta[inside] * alpha[inside]
    rho = np.sqrt(q[inside])
    rel = np.stack(
        (rho * (1 + z * a) * np.sqrt(1 - t[inside]), rho * (1 + z * b) * np.sqrt(t[inside])), -1
    )
    cov = np.zeros((len(a), 2, 2))
    cov[:, 0, 0], cov[:, 1, 1] = a**2, np.maximum(b, 1e-6 * a) ** 2
    p = gaussian_disc_probability(torch.as_tensor(rel), torch.as_tensor(cov), 1.0, 10).numpy()
    np.testing.assert_allclose(p, SIGMA, atol=1e-6)


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_decisions_near_the_boundary_are_the_quadratures(dtype):
    """Offsets placed within ±3% of each ray's exact boundary (where the table is least sure),
    for spreads from 4 cm to 1.6 m and minor/major ratios from 0.05 to 1, decide as the full
    quadrature does."""
    rng = np.random.default_rng(9)
    K, N = 256, 12
    major = 10 ** rng.uniform(-1.3, 0.3, N)
    minor = major * rng.uniform(0.05, 1.0, N)
    ang = rng.uniform(0, np.pi, N)
    cov = torch.as_tensor(_cov(major, minor, ang)[None], dtype=dtype)  # one person (1, N, 2, 2)
    mean = torch.as_tensor(rng.uniform(-2, 2, (1, N, 2)), dtype=dtype)
    # Per (rollout, step) a ray, its boundary from the exact root, then a point near it.
    psi = rng.uniform(0, 2 * np.pi, (K, N))
    du, dw = np.cos(psi), np.sin(psi)
    a, b = major[None] / R, minor[None] / R
    z = 1.6448536269514722
    x, y = du / (1 + z * a), dw / (1 + z * b)
    t = y**2 / (x**2 + y**2)
    q = exact_q(np.broadcast_to(a, t.shape), np.broadcast_to(b / a, t.shape), t, SIGMA)
    assert (q > 0).mean() > 0.5  # most rays cross a boundary
    rho = np.sqrt(np.clip(q, 0, None)) * rng.uniform(0.97, 1.03, t.shape) / np.sqrt(x**2 + y**2)
    c_u, c_w = rho * du * R, rho * dw * R
    ca, sa = np.cos(ang)[None], np.sin(ang)[None]
    rel = np.stack((c_u * ca - c_w * sa, c_u * sa + c_w * ca), -1)  # (K, N, 2)
    pos = torch.as_tensor(rel, dtype=dtype) + mean[0][None]
    ev = AnalyticRisk()
    fast = ev.evaluate(pos, mean, cov, R, SIGMA, need_probability=False)
    full = ev.evaluate(pos, mean, cov, R, SIGMA, need_probability=True)
    assert full.probability is not None
    assert ((full.probability - SIGMA).abs() < 0.01).float().mean() > 0.3  # at the threshold
    assert torch.equal(fast.violation, full.violation)


def test_off_grid_spreads():
    """A spread wider than r/σ never violates; one narrower than 10⁻³ r goes to the quadrature
    (and is a collision inside the disc)."""
    region = CriticalRegion.build(SIGMA, torch.device("cpu"), torch.float64)
    pos = torch.zeros(3, 1, 2, dtype=torch.float64)
    pos[1, 0, 0], pos[2, 0, 0] = 0.5 * R, 2 * R
    mean = torch.zeros(2, 1, 2, dtype=torch.float64)
    cov = torch.zeros(2, 1, 2, 2, dtype=torch.float64)
    cov[0, 0] = torch.diag(torch.tensor([(25 * R) ** 2, (5 * R) ** 2]))  # α = 25 > 1/σ
    cov[1, 0] = torch.diag(torch.tensor([(1e-4 * R) ** 2, (5e-5 * R) ** 2]))  # α = 1e-4
    dist = (pos[:, :, None] - mean.permute(1, 0, 2)[None]).norm(dim=-1)
    violated, undecided = region.decide(pos[None], mean[None], cov[None], R, dist[None])
    assert not bool(violated[0, :, 0, 0].any())
    flat = set(undecided.tolist())
    assert {k * 2 + 1 for k in range(3)} <= flat  # every rollout at the narrow person
    res = AnalyticRisk().evaluate(pos, mean, cov, R, SIGMA, need_probability=False)
    assert res.violation[:, 0, 1].tolist() == [True, True, False]
    assert not bool(res.violation[:, 0, 0].any())


def test_sigma_outside_the_table_takes_the_quadrature_and_build_says_why():
    """σ ≥ 0.5 (allowed by RiskConfig) is outside the table: decisions then come from the
    probability path, and building a table for it is a clear error."""
    rng = np.random.default_rng(2)
    K, N, H = 64, 8, 3
    pos = torch.as_tensor(rng.uniform(-1.5, 1.5, (K, N, 2)))
    mean = torch.as_tensor(rng.uniform(-0.5, 0.5, (H, N, 2)))
    cov = torch.as_tensor(_cov(rng.uniform(0.1, 1, (H, N)), rng.uniform(0.02, 0.1, (H, N)),
                               rng.uniform(0, np.pi, (H, N))))  # fmt: skip
    ev = AnalyticRisk()
    ev.prepare(0.6, torch.device("cpu"), torch.float64)
    fast = ev.evaluate(pos, mean, cov, R, 0.6, need_probability=False)
    full = ev.evaluate(pos, mean, cov, R, 0.6, need_probability=True)
    assert fast.probability is None
    assert torch.equal(fast.violation, full.violation)
    assert bool(fast.violation.any()) and not bool(fast.violation.all())
    for bad in (0.0, 0.5, 0.7):
        with pytest.raises(ValueError, match=r"needs 0 < σ < 0\.5"):
            CriticalRegion.build(bad, torch.device("cpu"), torch.float64)
