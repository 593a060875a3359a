"""Chance-constraint risk evaluators: collision probability of robot rollouts with predicted people.

The collision event at rollout k, step t, person o is ‖p_t^k − x_t^o‖ < r with the person's
position x_t^o ~ N(p̂_t^o, Σ_t^o) and r the sum of the robot and human radii. Every evaluator returns
per-(rollout, step, person) probabilities P_coll (K, N, H); the paper's chance constraint
P_safety = 1 − P_coll ≥ 1 − σ is violated when P_coll > σ.

* `MonteCarloRisk` — the paper's estimator (Algorithm 1): N_mc residual samples e ~ N(0, Σ_t^o)
  per person and step, shared by all rollouts; rollouts farther than r + max‖e‖ (or nearer than
  r − max‖e‖) are decided without touching the samples, which changes no result.
* `AnalyticRisk` — no sampling noise. Isotropic Σ = s²I: P_coll = F_ncχ²(r²/s²; 2, d²/s²) exactly,
  tabulated once on a normalised grid, and the decision P_coll > σ is exactly d < d*(s, r, σ) from a
  table of critical distances. Anisotropic Σ: a one-dimensional Gauss–Legendre quadrature along the
  minor axis with the major axis integrated in closed form (see `gaussian_disc_probability`).
* `DensityMCRisk` — DRA-MPPI's estimator (Trevisan, Mustafa et al. 2025): N_mc points drawn
  uniformly once per step in the box around all rollouts, the predicted density integrated over the
  robot disc by Monte Carlo, and the joint probability 1 − Π_o(1 − P_o) over people.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import torch
import torch.nn.functional as F
from scipy import optimize, special, stats

from xrdt.registry import Registry

__all__ = [
    "RISK_EVALUATORS",
    "AnalyticRisk",
    "DensityMCRisk",
    "MonteCarloRisk",
    "RiskEvaluator",
    "RiskResult",
    "disc_probability_reference",
    "gaussian_disc_probability",
    "make_risk_evaluator",
    "monte_carlo_reference",
]


@dataclass
class RiskResult:
    """Output of a risk evaluator for K rollouts, N steps and H people.

    probability: (K, N, H) collision probability with each person, or None when the evaluator
                 was asked for decisions only.
    violation:   (K, N, H) bool, P_coll > σ for each person (the paper's per-person constraint).
    joint:       (K, N) joint collision probability 1 − Π_o (1 − P_o), or None.
    """

    probability: torch.Tensor | None
    violation: torch.Tensor
    joint: torch.Tensor | None = None


def _relative(positions: torch.Tensor, mean: torch.Tensor) -> torch.Tensor:
    """Robot minus person positions: positions (K, N, 2), mean (H, N, 2) -> (K, N, H, 2)."""
    return positions[:, :, None, :] - mean.permute(1, 0, 2)[None]


def _is_isotropic(cov: torch.Tensor, rtol: float = 1e-6) -> torch.Tensor:
    """(H, N) bool: Σ = s² I to relative tolerance."""
    sxx, syy, sxy = cov[..., 0, 0], cov[..., 1, 1], cov[..., 0, 1]
    scale = (sxx + syy).clamp_min(1e-30)
    return ((sxx - syy).abs() <= rtol * scale) & (sxy.abs() <= rtol * scale)


class RiskEvaluator(ABC):
    """Interface of a chance-constraint evaluator."""

    name: str = "risk"

    @abstractmethod
    def evaluate(
        self,
        positions: torch.Tensor,
        mean: torch.Tensor,
        cov: torch.Tensor | None,
        radius: float,
        sigma: float,
        *,
        need_probability: bool = True,
        distance: torch.Tensor | None = None,
    ) -> RiskResult:
        """Risk of rollouts.

        positions: (K, N, 2) robot positions at steps 1..N (m).
        mean: (H, N, 2) predicted positions of H people at the same steps (m).
        cov: (H, N, 2, 2) covariance of the prediction error (m²), None for a deterministic one.
        radius: collision distance r (robot radius + human radius, m); sigma: risk level σ.
        need_probability: when False, an evaluator may skip probabilities and return decisions.
        distance: optional precomputed (K, N, H) ‖position − mean‖, to save recomputing it.
        """

    def prepare(self, sigma: float, device: torch.device, dtype: torch.dtype) -> None:
        """Build any tables now rather than on the first call (a planner calls this once)."""
        return None

    def probability(
        self, positions: torch.Tensor, mean: torch.Tensor, cov: torch.Tensor | None, radius: float
    ) -> torch.Tensor:
        """(K, N, H) collision probabilities."""
        res = self.evaluate(positions, mean, cov, radius, 0.5, need_probability=True)
        assert res.probability is not None
        return res.probability


# --------------------------------------------------------------------------------------------
# Monte Carlo over residuals (the paper's estimator)
# --------------------------------------------------------------------------------------------


def _cov_factor(cov: torch.Tensor) -> torch.Tensor:
    """Lower-triangular L with L Lᵀ = Σ for PSD 2×2 matrices (..., 2, 2), robust to singular Σ."""
    a = cov[..., 0, 0].clamp_min(0.0)
    b = cov[..., 1, 0]
    c = cov[..., 1, 1]
    l11 = a.sqrt()
    l21 = torch.where(l11 > 0, b / l11.clamp_min(1e-30), torch.zeros_like(b))
    l22 = (c - l21 * l21).clamp_min(0.0).sqrt()
    L = torch.zeros_like(cov)
    L[..., 0, 0] = l11
    L[..., 1, 0] = l21
    L[..., 1, 1] = l22
    return L


class MonteCarloRisk(RiskEvaluator):
    """The paper's estimator: P_safety = (1/N_mc) Σ_n 1(‖p − (p̂ + e_n)‖ ≥ r), e_n ~ N(0, Σ).

    The N_mc samples of each (person, step) are shared by all K rollouts. Work is chunked so that
    at most `chunk_elements` distance evaluations are held at once.
    """

    name = "mc"

    def __init__(
        self,
        num_samples: int = 1000,
        *,
        generator: torch.Generator | None = None,
        chunk_elements: int = 1 << 22,
    ) -> None:
        if num_samples < 1:
            raise ValueError(f"num_samples must be >= 1, got {num_samples}")
        self.num_samples = int(num_samples)
        self.generator = generator
        self.chunk_elements = int(chunk_elements)

    def evaluate(
        self,
        positions: torch.Tensor,
        mean: torch.Tensor,
        cov: torch.Tensor | None,
        radius: float,
        sigma: float,
        *,
        need_probability: bool = True,
        distance: torch.Tensor | None = None,
    ) -> RiskResult:
        K, N = positions.shape[:2]
        H = mean.shape[0]
        rel = _relative(positions, mean)  # (K, N, H, 2)
        if H == 0:
            empty = rel.new_zeros(K, N, 0)
            return RiskResult(empty, empty.bool(), rel.new_zeros(K, N))
        if cov is None:
            cov = torch.zeros(H, N, 2, 2, dtype=positions.dtype, device=positions.device)
        M = self.num_samples
        gen = self.generator
        z = torch.randn(N, H, M, 2, dtype=positions.dtype, device=positions.device, generator=gen)
        L = _cov_factor(cov).permute(1, 0, 2, 3)  # (N, H, 2, 2)
        e = torch.einsum("nhij,nhmj->nhmi", L, z)  # (N, H, M, 2) residual samples
        emax = torch.linalg.vector_norm(e, dim=-1).amax(dim=-1)  # (N, H)
        d = distance if distance is not None else torch.linalg.vector_norm(rel, dim=-1)
        # Rollouts at least r + max‖e‖ from a person's mean are safe for every sample, and those
        # within r − max‖e‖ unsafe for every sample: both are decided without the samples.
        count_safe = torch.where(d - emax >= radius, float(M), 0.0).to(positions.dtype)
        active = (d - emax < radius) & (d + emax >= radius)  # (K, N, H)
        groups = active.any(dim=0).reshape(-1).nonzero(as_tuple=True)[0]  # active (n, h) pairs
        if groups.numel() > 0:
            r2 = radius * radius
            # ‖c − e‖² < r²  ⟺  ‖e‖² − 2 c·e < r² − ‖c‖², one batched matrix product per group.
            rel_g = rel.permute(1, 2, 0, 3).reshape(N * H, K, 2)  # (NH, K, 2)
            e_g = e.reshape(N * H, M, 2)
            ee = (e_g * e_g).sum(-1)  # (NH, M)
            step = max(1, self.chunk_elements // (K * M))
            flat = count_safe.permute(1, 2, 0).reshape(N * H, K)
            act = active.permute(1, 2, 0).reshape(N * H, K)
            for s in range(0, groups.numel(), step):
                g = groups[s : s + step]
                c = rel_g[g]  # (G, K, 2)
                cc = (c * c).sum(-1)  # (G, K)
                lhs = torch.baddbmm(ee[g][:, None, :], c, e_g[g].transpose(1, 2), alpha=-2.0)
                unsafe = (lhs < (r2 - cc)[..., None]).sum(-1).to(positions.dtype)
                flat[g] = torch.where(act[g], M - unsafe, flat[g])
            count_safe = flat.reshape(N, H, K).permute(2, 0, 1)
        p_safety = count_safe / M
        prob = 1.0 - p_safety
        violation = p_safety < 1.0 - sigma
        joint = 1.0 - torch.prod(p_safety, dim=-1)
        return RiskResult(prob, violation, joint)


# --------------------------------------------------------------------------------------------
# Analytic (no sampling noise)
# --------------------------------------------------------------------------------------------

# kappa = r / s from 1e-2 (s = 100 r: P_coll < 5e-5) to 300 (s = r / 300, where the disc edge is
# flat on the scale of s and the table's edge value is within 1e-3 of the limit). The log-kappa
# step of 0.011 keeps bilinear interpolation within 1e-4 of the exact CDF (tests/test_risk.py).
_LOG_KAPPA = (math.log(1e-2), math.log(3e2), 961)
_DELTA = (-8.0, 8.0, 641)  # delta = (d - r) / s


@lru_cache(maxsize=1)
def _isotropic_table() -> np.ndarray:
    """P_coll(kappa, delta) for Σ = s²I on the normalised grid, (961, 641) float64 (0.6 s)."""
    lk = np.linspace(*_LOG_KAPPA)
    de = np.linspace(*_DELTA)
    kap, dl = np.meshgrid(np.exp(lk), de, indexing="ij")
    rho = np.maximum(kap + dl, 0.0)  # d / s; the region d < 0 is never queried
    return special.chndtr(kap**2, 2, rho**2)


def isotropic_collision_probability(d: np.ndarray, s: np.ndarray, r: float) -> np.ndarray:
    """Exact P(‖c − e‖ < r) for ‖c‖ = d, e ~ N(0, s²I), by scipy's noncentral χ² CDF."""
    d = np.asarray(d, dtype=np.float64)
    s = np.maximum(np.asarray(s, dtype=np.float64), 1e-300)
    return stats.ncx2.cdf((r / s) ** 2, 2, (d / s) ** 2)


@lru_cache(maxsize=16)
def _critical_table(sigma: float) -> tuple[np.ndarray, np.ndarray]:
    """Critical noncentrality for Σ = s²I: P_coll > σ ⟺ (d/s)² < ν*(κ), κ = r/s.

    Tabulated as g(κ) = ν*(κ)/κ² on 481 points of log κ (smooth, so linear interpolation is
    accurate). ν* is found by root finding where even d = 0 exceeds σ; below that κ it is
    continued by its local model ν* = (P_0 − σ)/c with P_0 = 1 − exp(−κ²/2) and
    c = −∂P/∂ν|₀ = (κ²/4)·exp(−κ²/2), which is negative there (no distance violates) and joins the
    roots smoothly — tabulating d* itself would put a square-root cusp at that κ.
    Returns (log κ grid, g).
    """
    lk = np.linspace(_LOG_KAPPA[0], _LOG_KAPPA[1], 481)
    g = np.empty_like(lk)
    for i, k in enumerate(np.exp(lk)):
        p0 = -np.expm1(-0.5 * k * k)
        c = 0.25 * k * k * np.exp(-0.5 * k * k)
        if p0 <= sigma:
            g[i] = (p0 - sigma) / max(c, 1e-300) / (k * k)
            continue

        def f(nu: float, k: float = k) -> float:
            return float(special.chndtr(k * k, 2, nu)) - sigma

        hi = max(1.0, (k + 1.0) ** 2)
        while f(hi) > 0:
            hi *= 2.0
        g[i] = optimize.brentq(f, 0.0, hi, xtol=1e-13, rtol=1e-13) / (k * k)
    return lk, g


def gaussian_disc_probability(
    rel: torch.Tensor, cov: torch.Tensor, radius: float, nodes: int = 10
) -> torch.Tensor:
    """P(‖rel − e‖ < r) for e ~ N(0, Σ), any PSD Σ. rel (A, 2), cov (A, 2, 2) -> (A,).

    Method: rotate into Σ's eigenframe (major std a along u, minor std b along w). Conditioning on
    the minor coordinate x of e, the major coordinate lies in the disc's chord
    |y − c_u| < h(x) = √(r² − (x − c_w)²) with probability Φ((c_u + h)/a) − Φ((c_u − h)/a), so

        P = ∫ N(x; 0, b²) [Φ((c_u + h(x))/a) − Φ((c_u − h(x))/a)] dx   over |x − c_w| < r.

    With x = c_w + r sin φ the chord's square-root ends become smooth. The range is cut to
    |x| ≤ 9b (the Gaussian factor is below 1e-17 beyond) and split at x = ±1.5b, ±4b (so a
    Gaussian much narrower than the disc is resolved, e.g. at d = 0) and where h(x) = |c_u| (the
    kinks of the bracket); each of the seven pieces gets `nodes` Gauss–Legendre nodes.

    Near-singular Σ: the minor variance is det Σ / λ_major (no cancellation of tr/2 − rad) and
    is floored at (1e-4 r)² in float32 (1e-9 r in float64), a tenth of a millimetre for the
    Husky's r: in float32 the minor variance of Σ ≈ diag(0.05, 5e-12) is rounding noise, and
    without the floor the φ-range of the narrow Gaussian fell below float32 resolution and a
    near-certain collision came out as P ≈ 0. The error against an adaptive quadrature is in
    tests/test_risk.py and benchmarks/risk_agreement.py: below 1e-4 in float32, 1e-5 in
    float64, including d = 0 and minor/major variance ratios down to 1e-10.
    """
    dtype = rel.dtype
    sxx, syy, sxy = cov[:, 0, 0], cov[:, 1, 1], cov[:, 0, 1]
    half_tr = 0.5 * (sxx + syy)
    rad = torch.sqrt((0.5 * (sxx - syy)) ** 2 + sxy**2)
    lam_major = (half_tr + rad).clamp_min(1e-18)
    det = (sxx * syy - sxy * sxy).clamp_min(0.0)
    lam_minor = torch.minimum(det / lam_major, lam_major)
    ang = 0.5 * torch.atan2(2 * sxy, sxx - syy)  # major axis direction
    u = torch.stack((torch.cos(ang), torch.sin(ang)), -1)
    w = torch.stack((-torch.sin(ang), torch.cos(ang)), -1)
    c_u = (rel * u).sum(-1)
    c_w = (rel * w).sum(-1)
    r = float(radius)
    a = lam_major.sqrt()
    b = lam_minor.sqrt().clamp_min((1e-9 if dtype == torch.float64 else 1e-4) * r)

    def phi_of(x: torch.Tensor) -> torch.Tensor:
        return torch.asin(((x - c_w) / r).clamp(-1.0, 1.0))

    # Range in phi where x = c_w + r sin(phi) lies within |x| <= 9 b.
    lo = phi_of(-9.0 * b)
    hi = phi_of(9.0 * b)
    # Kinks at |x - c_w| = sqrt(r² - c_u²), i.e. cos(phi) = |c_u| / r.
    kink = torch.acos((c_u.abs() / r).clamp(0.0, 1.0))
    inner = [phi_of(k * b) for k in (-4.0, -1.5, 1.5, 4.0)]
    cuts = torch.stack([-kink, kink, *inner], -1)
    cuts = torch.maximum(torch.minimum(cuts, hi[:, None]), lo[:, None])
    bounds = torch.cat((lo[:, None], cuts, hi[:, None]), -1).sort(-1).values  # (A, 8)

    nodes_np, weights_np = np.polynomial.legendre.leggauss(nodes)
    xg = torch.as_tensor(nodes_np, dtype=dtype, device=rel.device)
    wg = torch.as_tensor(weights_np, dtype=dtype, device=rel.device)
    left = bounds[:, :-1, None]  # (A, P, 1)
    width = (bounds[:, 1:] - bounds[:, :-1])[..., None]
    phi = left + 0.5 * width * (xg + 1.0)  # (A, P, M)
    weight = 0.5 * width * wg
    cphi = torch.cos(phi)
    x = c_w[:, None, None] + r * torch.sin(phi)
    h = r * cphi
    inv_sqrt2a = (1.0 / (math.sqrt(2.0) * a))[:, None, None]
    cu = c_u[:, None, None]
    bracket = 0.5 * (torch.erf((cu + h) * inv_sqrt2a) - torch.erf((cu - h) * inv_sqrt2a))
    bb = b[:, None, None]
    gauss = torch.exp(-0.5 * (x / bb) ** 2) / (math.sqrt(2 * math.pi) * bb)
    val = (weight * gauss * bracket * h).sum(dim=(-1, -2))
    return val.clamp(0.0, 1.0)


class AnalyticRisk(RiskEvaluator):
    """Collision probability without sampling noise (see the module docstring).

    Isotropic Σ: probabilities by bilinear lookup in a table of the exact noncentral-χ² CDF over
    (log(r/s), (d − r)/s) (error < 1e-4; tests/test_risk.py), decisions by the exact critical
    distance d < r + s·δ*(r/s, σ). Anisotropic Σ: the quadrature `gaussian_disc_probability`, run
    only where the bounds 1 − exp(−(r−d)²/2a²) ≤ P_coll ≤ exp(−(d−r)²/2a²) (a the major std) leave
    the answer open; elsewhere those bounds decide and the probability is below 1e-7 or the
    decision is certain.
    """

    name = "analytic"

    def __init__(self, nodes: int = 10) -> None:
        self.nodes = nodes
        self._tables: dict[tuple[torch.device, torch.dtype], torch.Tensor] = {}
        self._critical: dict[tuple[float, torch.device, torch.dtype], tuple] = {}

    def _table(self, device: torch.device, dtype: torch.dtype) -> torch.Tensor:
        key = (device, dtype)
        if key not in self._tables:
            self._tables[key] = torch.as_tensor(_isotropic_table(), dtype=dtype, device=device)[
                None, None
            ]
        return self._tables[key]

    def prepare(self, sigma: float, device: torch.device, dtype: torch.dtype) -> None:
        self._table(device, dtype)
        self.critical_distance(torch.ones(1, device=device, dtype=dtype), 1.0, sigma)

    def _iso_probability(self, d: torch.Tensor, s: torch.Tensor, r: float) -> torch.Tensor:
        """Lookup of P_coll for distances d (...) and stds s broadcastable to d."""
        s = s.clamp_min(r * 1e-4)
        lk = torch.log(r / s).expand_as(d)
        dl = (d - r) / s
        gx = (dl - _DELTA[0]) / (_DELTA[1] - _DELTA[0]) * 2 - 1
        gy = (lk - _LOG_KAPPA[0]) / (_LOG_KAPPA[1] - _LOG_KAPPA[0]) * 2 - 1
        grid = torch.stack((gx, gy), -1).reshape(1, 1, -1, 2)
        tab = self._table(d.device, d.dtype)
        p = F.grid_sample(tab, grid, mode="bilinear", padding_mode="border", align_corners=True)
        return p.reshape(d.shape)

    def critical_distance(self, s: torch.Tensor, r: float, sigma: float) -> torch.Tensor:
        """d*(s) such that P_coll > σ ⟺ d < d* for Σ = s²I; same shape as s."""
        key = (float(sigma), s.device, s.dtype)
        if key not in self._critical:
            lk_grid, g = _critical_table(float(sigma))
            self._critical[key] = (
                float(lk_grid[0]),
                float(lk_grid[1] - lk_grid[0]),
                torch.as_tensor(g, dtype=s.dtype, device=s.device),
            )
        lk0, dlk, g_t = self._critical[key]
        n = g_t.numel()
        lk_max = lk0 + dlk * (n - 1)
        s_c = s.clamp_min(1e-12)
        kappa = r / s_c
        lk = torch.log(kappa).clamp(lk0, lk_max)
        pos = (lk - lk0) / dlk
        i0 = pos.floor().long().clamp(0, n - 2)
        f = pos - i0
        g_i = g_t[i0] * (1 - f) + g_t[i0 + 1] * f
        rho = kappa * g_i.clamp_min(0).sqrt()
        # Beyond the table (s < r/300) the disc edge is flat on the scale of s: keep the
        # normalised gap delta* = rho* - kappa of the last entry.
        k_max = math.exp(lk_max)
        delta_max = k_max * math.sqrt(max(float(g_t[-1]), 0.0)) - k_max
        rho = torch.where(kappa > k_max, kappa + delta_max, rho)
        return s_c * rho

    def evaluate(
        self,
        positions: torch.Tensor,
        mean: torch.Tensor,
        cov: torch.Tensor | None,
        radius: float,
        sigma: float,
        *,
        need_probability: bool = True,
        distance: torch.Tensor | None = None,
    ) -> RiskResult:
        K, N = positions.shape[:2]
        H = mean.shape[0]
        if H == 0:
            empty = positions.new_zeros(K, N, 0)
            return RiskResult(empty, empty.bool(), positions.new_zeros(K, N))
        if distance is None:
            distance = torch.linalg.vector_norm(_relative(positions, mean), dim=-1)
        d = distance
        if cov is None:
            violation = d < radius
            prob = violation.to(d.dtype) if need_probability else None
        else:
            iso = _is_isotropic(cov)  # (H, N)
            s_iso = (0.5 * (cov[..., 0, 0] + cov[..., 1, 1])).clamp_min(0).sqrt()  # (H, N)
            s_b = s_iso.transpose(0, 1)[None]  # (1, N, H)
            dstar = self.critical_distance(s_b, radius, sigma)
            violation = d < dstar
            prob = self._iso_probability(d, s_b, radius) if need_probability else None
            if not bool(iso.all()):
                prob, violation = self._anisotropic(
                    _relative(positions, mean),
                    d,
                    cov,
                    iso,
                    radius,
                    sigma,
                    prob,
                    violation,
                    need_probability,
                )
        joint = None
        if prob is not None:
            joint = 1.0 - torch.prod(1.0 - prob, dim=-1)
        return RiskResult(prob, violation, joint)

    def _anisotropic(
        self,
        rel: torch.Tensor,
        d: torch.Tensor,
        cov: torch.Tensor,
        iso: torch.Tensor,
        radius: float,
        sigma: float,
        prob: torch.Tensor | None,
        violation: torch.Tensor,
        need_probability: bool,
    ) -> tuple[torch.Tensor | None, torch.Tensor]:
        sxx, syy, sxy = cov[..., 0, 0], cov[..., 1, 1], cov[..., 0, 1]
        lam = (0.5 * (sxx + syy) + torch.sqrt((0.5 * (sxx - syy)) ** 2 + sxy**2)).clamp_min(0)
        lam_minor = torch.minimum((sxx * syy - sxy * sxy).clamp_min(0) / lam.clamp_min(1e-30), lam)
        a = lam.sqrt().transpose(0, 1)[None]  # (1, N, H) major std
        b = lam_minor.sqrt().transpose(0, 1)[None]  # minor std
        aniso = (~iso).transpose(0, 1)[None].expand_as(d)
        # Bounds from ‖e‖ <= a ‖z‖ with z standard normal in 2D (P(‖z‖ >= q) = exp(-q²/2)).
        a_c = a.clamp_min(1e-12)
        gap = d - radius
        upper = torch.where(gap > 0, torch.exp(-0.5 * (gap / a_c) ** 2), torch.ones_like(d))
        lower = torch.where(gap < 0, 1.0 - torch.exp(-0.5 * (gap / a_c) ** 2), torch.zeros_like(d))
        # Tighter for elongated Σ, in its eigenframe where the two coordinates are independent:
        # the disc lies in the strips |c_u − y| < r and |c_w − x| < r (upper bounds) and holds
        # the square of half-side r/√2 (lower bound).
        ang = (0.5 * torch.atan2(2 * sxy, sxx - syy)).transpose(0, 1)[None]
        cos, sin = torch.cos(ang), torch.sin(ang)
        c_u = rel[..., 0] * cos + rel[..., 1] * sin
        c_w = -rel[..., 0] * sin + rel[..., 1] * cos
        inv_a = 1.0 / (math.sqrt(2.0) * a_c)
        inv_b = 1.0 / (math.sqrt(2.0) * b.clamp_min(1e-12))

        def mass(c: torch.Tensor, half: float, inv: torch.Tensor) -> torch.Tensor:
            return 0.5 * (torch.erf((c + half) * inv) - torch.erf((c - half) * inv))

        half = radius / math.sqrt(2.0)
        upper = torch.minimum(
            upper, torch.minimum(mass(c_u, radius, inv_a), mass(c_w, radius, inv_b))
        )
        lower = torch.maximum(lower, mass(c_u, half, inv_a) * mass(c_w, half, inv_b))
        if need_probability:
            open_ = aniso & (upper > 1e-7) & (lower < 1.0 - 1e-7)
        else:
            open_ = aniso & (upper > sigma) & (lower <= sigma)
        violation = torch.where(aniso, lower > sigma, violation)
        if prob is not None:
            # Outside the open band the bounds pin P_coll to within 1e-7 of 0 or of 1.
            pinned = torch.where(upper <= 1e-7, torch.zeros_like(d), torch.ones_like(d))
            prob = torch.where(aniso, pinned, prob)
        idx = open_.nonzero(as_tuple=False)
        if idx.shape[0] > 0:
            k, n, h = idx[:, 0], idx[:, 1], idx[:, 2]
            p = torch.cat(
                [
                    gaussian_disc_probability(
                        rel[k[s : s + 65536], n[s : s + 65536], h[s : s + 65536]],
                        cov[h[s : s + 65536], n[s : s + 65536]],
                        radius,
                        self.nodes,
                    )
                    for s in range(0, idx.shape[0], 65536)
                ]
            )
            violation = violation.clone()
            violation[k, n, h] = p > sigma
            if prob is not None:
                prob = prob.clone()
                prob[k, n, h] = p
        return prob, violation


# --------------------------------------------------------------------------------------------
# DRA-MPPI's spatial Monte Carlo integration
# --------------------------------------------------------------------------------------------


def _gaussian_density(x: torch.Tensor, mean: torch.Tensor, cov: torch.Tensor) -> torch.Tensor:
    """N(x; mean, cov) for points x (M, 2) and H Gaussians mean (H, 2), cov (H, 2, 2) -> (M, H)."""
    sxx, syy, sxy = cov[:, 0, 0], cov[:, 1, 1], cov[:, 0, 1]
    det = (sxx * syy - sxy * sxy).clamp_min(1e-20)
    dx = x[:, None, 0] - mean[None, :, 0]
    dy = x[:, None, 1] - mean[None, :, 1]
    q = (syy * dx * dx - 2 * sxy * dx * dy + sxx * dy * dy) / det
    return torch.exp(-0.5 * q) / (2 * math.pi * det.sqrt())


class DensityMCRisk(RiskEvaluator):
    """DRA-MPPI's estimator: P̂_o(q) = (A_box / N_mc) Σ_j 1(‖x_j − q‖ < r) p_o(x_j).

    Per step the N_mc points x_j are drawn once, uniformly in the bounding box of all K rollout
    positions grown by r, and shared by every rollout. The joint probability over people is
    1 − Π_o (1 − P̂_o). (DRA-MPPI writes the joint as the integral of 1 − Π_o(1 − p_o(x)) over the
    disc; for the small per-point masses involved the two agree to first order, and the form used
    here keeps per-person probabilities for diagnostics.) Covariances are floored at
    `min_variance` so that deterministic predictions have a density.

    Per step the work is one (R × M) distance test and one matrix product with the densities,
    restricted to rollouts within r + 7a of some person and to points within 7a + r of some
    person (a the person's major std): the density beyond is below exp(-24.5) of its peak, so the
    skipped terms change no probability by more than 1e-9. The cost is O(K · N · N_mc), which is
    why DRA-MPPI is the slowest planner here on a CPU (benchmarks/planner.py).
    """

    name = "density"

    def __init__(
        self,
        num_samples: int = 20_000,
        *,
        generator: torch.Generator | None = None,
        min_variance: float = 1e-4,
        chunk_elements: int = 1 << 23,
    ) -> None:
        if num_samples < 1:
            raise ValueError(f"num_samples must be >= 1, got {num_samples}")
        self.num_samples = int(num_samples)
        self.generator = generator
        self.min_variance = float(min_variance)
        self.chunk_elements = int(chunk_elements)

    def evaluate(
        self,
        positions: torch.Tensor,
        mean: torch.Tensor,
        cov: torch.Tensor | None,
        radius: float,
        sigma: float,
        *,
        need_probability: bool = True,
        distance: torch.Tensor | None = None,
    ) -> RiskResult:
        K, N = positions.shape[:2]
        H = mean.shape[0]
        dtype, dev = positions.dtype, positions.device
        prob = torch.zeros(K, N, H, dtype=dtype, device=dev)
        if H == 0:
            return RiskResult(prob, prob.bool(), prob.new_zeros(K, N))
        eye = torch.eye(2, dtype=dtype, device=dev)
        if cov is None:
            cov = torch.zeros(H, N, 2, 2, dtype=dtype, device=dev)
        cov = cov + self.min_variance * eye
        sxx, syy, sxy = cov[..., 0, 0], cov[..., 1, 1], cov[..., 0, 1]
        a_major = (0.5 * (sxx + syy) + torch.sqrt((0.5 * (sxx - syy)) ** 2 + sxy**2)).sqrt()
        reach = radius + 7.0 * a_major  # (H, N)
        if distance is None:
            distance = torch.linalg.vector_norm(_relative(positions, mean), dim=-1)
        near = distance < reach.transpose(0, 1)[None]
        r2 = radius * radius
        M = self.num_samples
        lo_all = positions.amin(dim=0) - radius  # (N, 2) box around all rollouts, grown by r
        hi_all = positions.amax(dim=0) + radius
        for t in range(N):
            rows = near[:, t].any(dim=1).nonzero(as_tuple=True)[0]
            if rows.numel() == 0:
                continue
            lo, hi = lo_all[t], hi_all[t]
            ext = (hi - lo).clamp_min(1e-9)
            area = float(ext[0] * ext[1])
            centre = 0.5 * (lo + hi)  # coordinates relative to the box centre keep float32 exact
            pts = lo + torch.rand(M, 2, dtype=dtype, device=dev, generator=self.generator) * ext
            pts = pts - centre
            mu = mean[:, t] - centre
            gap = torch.linalg.vector_norm(pts[:, None, :] - mu[None], dim=-1)  # (M, H)
            cols = (gap < reach[:, t][None]).any(dim=1).nonzero(as_tuple=True)[0]
            if cols.numel() == 0:
                continue
            x = pts[cols]
            dens = _gaussian_density(x, mu, cov[:, t])  # (C, H)
            xx = (x * x).sum(-1)[None, :]
            q_all = positions[rows, t] - centre
            step = max(1, self.chunk_elements // max(1, cols.numel()))
            est = []
            for s in range(0, rows.numel(), step):
                q = q_all[s : s + step]
                d2 = torch.addmm(xx, q, x.T, alpha=-2.0)
                d2 += (q * q).sum(-1)[:, None]
                est.append((d2 < r2).to(dtype) @ dens)
            p = torch.cat(est) * (area / M)  # (R, H)
            prob[rows, t] = torch.where(near[rows, t], p, torch.zeros_like(p)).clamp(0, 1)
        joint = 1.0 - torch.prod(1.0 - prob, dim=-1)
        return RiskResult(prob, prob > sigma, joint)


# Each factory takes (mc_samples, density_samples, generator) and uses what it needs.
RISK_EVALUATORS: Registry[Callable[[int, int, torch.Generator | None], RiskEvaluator]] = Registry(
    "risk evaluator"
)
RISK_EVALUATORS.register(
    "analytic", lambda mc, dens, gen: AnalyticRisk(), "exact, no sampling noise (default)"
)
RISK_EVALUATORS.register(
    "mc", lambda mc, dens, gen: MonteCarloRisk(mc, generator=gen), "the paper's N_mc residuals"
)
RISK_EVALUATORS.register(
    "density",
    lambda mc, dens, gen: DensityMCRisk(dens, generator=gen),
    "DRA-MPPI's spatial Monte Carlo",
)


def make_risk_evaluator(
    name: str,
    *,
    mc_samples: int = 1000,
    density_samples: int = 20_000,
    generator: torch.Generator | None = None,
) -> RiskEvaluator:
    """Evaluator by name (`RISK_EVALUATORS`: "analytic", "mc" or "density")."""
    return RISK_EVALUATORS.get(name)(mc_samples, density_samples, generator)


def monte_carlo_reference(
    rel: torch.Tensor,
    cov: torch.Tensor,
    radius: float,
    samples: int = 1_000_000,
    seed: int = 0,
    chunk: int = 8,
) -> torch.Tensor:
    """Brute-force reference P(‖rel − e‖ < r), e ~ N(0, Σ), with `samples` draws per query.

    rel (A, 2), cov (A, 2, 2) -> (A,) float64. For checking evaluators (tests, benchmarks): its
    standard error is at most 0.5/√samples (5e-4 at the default 10⁶).
    """
    gen = torch.Generator().manual_seed(seed)
    z = torch.randn(samples, 2, dtype=torch.float64, generator=gen)
    L = _cov_factor(cov.to(torch.float64))
    rel = rel.to(torch.float64)
    out = torch.empty(rel.shape[0], dtype=torch.float64)
    r2 = float(radius) ** 2
    for s in range(0, rel.shape[0], chunk):
        e = torch.einsum("aij,mj->ami", L[s : s + chunk], z)  # (a, M, 2)
        diff = rel[s : s + chunk, None, :] - e
        out[s : s + chunk] = ((diff * diff).sum(-1) < r2).to(torch.float64).mean(-1)
    return out


def disc_probability_reference(rel: np.ndarray, cov: np.ndarray, radius: float) -> np.ndarray:
    """Reference P(‖rel − e‖ < r), e ~ N(0, Σ), by scipy's adaptive quadrature (float64, slow).

    rel (A, 2), cov (A, 2, 2) -> (A,). The same one-dimensional integral as
    `gaussian_disc_probability` (minor axis, major axis in closed form) but written in the
    standardised minor coordinate z = x / b and integrated adaptively, so it stays exact for
    near-singular Σ; for b < 1e-9 r it takes the limit b → 0. For checking evaluators."""
    from scipy import integrate

    rel = np.asarray(rel, dtype=np.float64).reshape(-1, 2)
    cov = np.asarray(cov, dtype=np.float64).reshape(-1, 2, 2)
    r = float(radius)
    out = np.empty(len(rel))
    for i, (c, S) in enumerate(zip(rel, cov, strict=True)):
        lam, vec = np.linalg.eigh(0.5 * (S + S.T))  # ascending: minor, major
        b, a = math.sqrt(max(lam[0], 0.0)), math.sqrt(max(lam[1], 1e-300))
        cw, cu = float(c @ vec[:, 0]), float(c @ vec[:, 1])

        def bracket(x: float, cu: float = cu, cw: float = cw, a: float = a) -> float:
            h2 = r * r - (x - cw) ** 2
            if h2 <= 0:
                return 0.0
            h = math.sqrt(h2)
            return 0.5 * (
                math.erf((cu + h) / (math.sqrt(2) * a)) - math.erf((cu - h) / (math.sqrt(2) * a))
            )

        if b < 1e-9 * r:
            out[i] = bracket(0.0)
            continue
        lo, hi = max(-12.0, (cw - r) / b), min(12.0, (cw + r) / b)
        if lo >= hi:
            out[i] = 0.0
            continue
        half = math.sqrt(max(r * r - cu * cu, 0.0))
        pts = [p for p in ((cw - half) / b, (cw + half) / b, 0.0) if lo < p < hi]
        out[i] = integrate.quad(
            lambda z, b=b, bracket=bracket: (
                math.exp(-0.5 * z * z) / math.sqrt(2 * math.pi) * bracket(b * z)
            ),
            lo,
            hi,
            points=pts or None,
            epsabs=1e-12,
            epsrel=1e-10,
            limit=500,
        )[0]
    return out
