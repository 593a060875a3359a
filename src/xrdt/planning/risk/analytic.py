"""Collision probability without sampling noise: exact noncentral χ² for isotropic Σ, a
one-dimensional Gauss–Legendre quadrature for anisotropic Σ, and for decisions alone the
tabulated critical region (critical_region.py) with that quadrature inside its error band."""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
import torch
import torch.nn.functional as F
from scipy import optimize, special, stats

from xrdt.geometry import planar_norm
from xrdt.planning.risk.base import (
    RiskEvaluator,
    RiskResult,
    _is_isotropic,
    _principal_stds,
    _relative,
)
from xrdt.planning.risk.critical_region import CriticalRegion, supports

# kappa = r / s from 1e-2 (s = 100 r: P_coll < 5e-5) to 300 (s = r / 300, where the disc edge is
# flat on the scale of s and the table's edge value is within 1e-3 of the limit). The log-kappa
# step of 0.011 keeps bilinear interpolation within 1e-4 of the exact CDF
# (tests/planning/test_risk.py).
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
    tests/planning/test_risk.py and benchmarks/risk_agreement.py: below 1e-4 in float32, 1e-5 in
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
    (log(r/s), (d − r)/s) (error < 1e-4; tests/planning/test_risk.py), decisions by the exact
    critical distance d < r + s·δ*(r/s, σ). Anisotropic Σ, decisions only (HA-MPPI's hard
    constraint): the tabulated critical region (critical_region.py), with the quadrature
    `gaussian_disc_probability` inside its error band; probabilities: the quadrature, run only
    where the bounds 1 − exp(−(r−d)²/2a²) ≤ P_coll ≤ exp(−(d−r)²/2a²) (a the major std) and the
    eigenframe strip bounds leave the answer open (elsewhere P_coll is within 1e-7 of 0 or 1).
    """

    name = "analytic"

    def __init__(self, nodes: int = 10) -> None:
        self.nodes = nodes
        self._tables: dict[tuple[torch.device, torch.dtype], torch.Tensor] = {}
        self._critical: dict[tuple[float, torch.device, torch.dtype], tuple] = {}
        self._regions: dict[tuple[float, torch.device, torch.dtype], CriticalRegion] = {}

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
        if supports(sigma):
            self._region(sigma, device, dtype)

    def _region(self, sigma: float, device: torch.device, dtype: torch.dtype) -> CriticalRegion:
        key = (float(sigma), device, dtype)
        if key not in self._regions:
            self._regions[key] = CriticalRegion.build(sigma, device, dtype)
        return self._regions[key]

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

    def critical_of(self, cov: torch.Tensor, radius: float, sigma: float) -> torch.Tensor:
        """d* (B, 1, N, H) of covariances cov (B, H, N, 2, 2) taken as isotropic, as
        `evaluate_batch` compares the distances with."""
        s_iso = (0.5 * (cov[..., 0, 0] + cov[..., 1, 1])).clamp_min(0).sqrt()
        return self.critical_distance(s_iso.transpose(1, 2)[:, None], radius, sigma)

    def critical_distance(self, s: torch.Tensor, r: float, sigma: float) -> torch.Tensor:
        """d*(s) such that P_coll > σ ⟺ d < d* for Σ = s²I; same shape as s."""
        key = (float(sigma), s.device, s.dtype)
        if key not in self._critical:
            lk_grid, g = _critical_table(float(sigma))
            # The last entry's normalised gap, kept on the host: read per call it was a host
            # sync inside the planner's scoring.
            last = max(float(g[-1]), 0.0)
            self._critical[key] = (
                float(lk_grid[0]),
                float(lk_grid[1] - lk_grid[0]),
                torch.as_tensor(g, dtype=s.dtype, device=s.device),
                last,
            )
        lk0, dlk, g_t, g_last = self._critical[key]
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
        delta_max = k_max * math.sqrt(g_last) - k_max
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
        res = self.evaluate_batch(
            positions[None],
            mean[None],
            None if cov is None else cov[None],
            radius,
            sigma,
            need_probability=need_probability,
            distance=None if distance is None else distance[None],
        )
        return RiskResult(
            None if res.probability is None else res.probability[0],
            res.violation[0],
            None if res.joint is None else res.joint[0],
        )

    def evaluate_batch(
        self,
        positions: torch.Tensor,
        mean: torch.Tensor,
        cov: torch.Tensor | None,
        radius: float,
        sigma: float,
        *,
        need_probability: bool = True,
        distance: torch.Tensor | None = None,
        isotropic: bool | None = None,
        critical: torch.Tensor | None = None,
    ) -> RiskResult:
        """critical: d*(s) (B, 1, N, H) of `critical_distance` for these isotropic Σ, when the
        caller has it (it depends on Σ alone: the planner computes it once per step)."""
        B, K, N = positions.shape[:3]
        H = mean.shape[1]
        if H == 0:
            empty = positions.new_zeros(B, K, N, 0)
            return RiskResult(empty, empty.bool(), positions.new_zeros(B, K, N))
        if distance is None:
            distance = planar_norm(_relative(positions, mean))
        d = distance
        violation: torch.Tensor | None
        if cov is None:
            violation = d < radius
            prob = violation.to(d.dtype) if need_probability else None
        else:
            iso = _is_isotropic(cov)  # (B, H, N)
            if isotropic:  # known to the caller: no host sync to find out
                any_iso = all_iso = True
            else:
                any_iso, all_iso = bool(iso.any()), bool(iso.all())
            s_iso = (0.5 * (cov[..., 0, 0] + cov[..., 1, 1])).clamp_min(0).sqrt()  # (B, H, N)
            s_b = s_iso.transpose(1, 2)[:, None]  # (B, 1, N, H)
            # Decisions alone come from the critical-region table where it covers σ; otherwise
            # (σ >= 0.5) the anisotropic entries take the probability path.
            table = not need_probability and supports(sigma)
            iso_violation = None
            if any_iso or not table:
                if critical is None:
                    critical = self.critical_distance(s_b, radius, sigma)
                iso_violation = d < critical
            violation = iso_violation
            prob = self._iso_probability(d, s_b, radius) if need_probability else None
            if not all_iso and table:
                violation = self._anisotropic_decisions(
                    positions, mean, d, cov, iso, radius, sigma, iso_violation
                )
            elif not all_iso:
                assert violation is not None
                p_iso = prob if prob is not None else torch.zeros_like(d)
                p_all, violation = self._anisotropic_probability(
                    _relative(positions, mean), d, cov, iso, radius, sigma, p_iso, violation
                )
                prob = p_all if need_probability else None
        joint = None
        if prob is not None:
            joint = 1.0 - torch.prod(1.0 - prob, dim=-1)
        assert violation is not None
        return RiskResult(prob, violation, joint)

    def _quadrature(self, rel: torch.Tensor, cov: torch.Tensor, radius: float) -> torch.Tensor:
        """`gaussian_disc_probability` of offsets rel (M, 2) and covariances cov (M, 2, 2), in
        chunks that bound its (chunk, 7, nodes) buffers."""
        chunk = 65536
        return torch.cat(
            [
                gaussian_disc_probability(
                    rel[s : s + chunk], cov[s : s + chunk], radius, self.nodes
                )
                for s in range(0, rel.shape[0], chunk)
            ]
        )

    def _anisotropic_decisions(
        self,
        positions: torch.Tensor,
        mean: torch.Tensor,
        d: torch.Tensor,
        cov: torch.Tensor,
        iso: torch.Tensor,
        radius: float,
        sigma: float,
        violation: torch.Tensor | None,
    ) -> torch.Tensor:
        """P_coll > σ for the anisotropic (person, step)s (violation: the isotropic decisions,
        None when there are none): the tabulated critical region (critical_region.py) where it
        is certain, the full quadrature inside its error band, so the decisions are the
        quadrature's."""
        region = self._region(sigma, positions.device, positions.dtype)
        violated, flat = region.decide(positions, mean, cov, radius, d)
        _, K, N, H = d.shape
        if violation is not None:
            aniso = (~iso).transpose(1, 2)[:, None]
            violated = torch.where(aniso, violated, violation)
            bnh = (flat // (K * N * H)) * (N * H) + flat % (N * H)
            keep = (~iso).transpose(1, 2).reshape(-1)[bnh]
            flat = flat[keep]
        if flat.numel() > 0:
            b, k = flat // (K * N * H), (flat // (N * H)) % K
            n, h = (flat // H) % N, flat % H
            rel = positions[b, k, n] - mean[b, h, n]
            violated = violated.contiguous()
            violated.view(-1)[flat] = self._quadrature(rel, cov[b, h, n], radius) > sigma
        return violated

    def _anisotropic_probability(
        self,
        rel: torch.Tensor,
        d: torch.Tensor,
        cov: torch.Tensor,
        iso: torch.Tensor,
        radius: float,
        sigma: float,
        prob: torch.Tensor,
        violation: torch.Tensor,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Probabilities and decisions of the anisotropic (person, step)s: rigorous bounds pin
        P_coll within 1e-7 of 0 or 1 where they can, the quadrature gives the rest."""
        sxx, syy, sxy = cov[..., 0, 0], cov[..., 1, 1], cov[..., 0, 1]
        major, minor = _principal_stds(cov)
        a = major.transpose(1, 2)[:, None]  # (B, 1, N, H) major std
        b = minor.transpose(1, 2)[:, None]  # minor std
        aniso = (~iso).transpose(1, 2)[:, None].expand_as(d)
        # Bounds from ‖e‖ <= a ‖z‖ with z standard normal in 2D (P(‖z‖ >= q) = exp(-q²/2)).
        a_c = a.clamp_min(1e-12)
        gap = d - radius
        upper = torch.where(gap > 0, torch.exp(-0.5 * (gap / a_c) ** 2), torch.ones_like(d))
        lower = torch.where(gap < 0, 1.0 - torch.exp(-0.5 * (gap / a_c) ** 2), torch.zeros_like(d))
        # Tighter for elongated Σ, in its eigenframe where the two coordinates are independent:
        # the disc lies in the strips |c_u − y| < r and |c_w − x| < r (upper bounds) and holds
        # the square of half-side r/√2 (lower bound).
        ang = (0.5 * torch.atan2(2 * sxy, sxx - syy)).transpose(1, 2)[:, None]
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
        open_ = aniso & (upper > 1e-7) & (lower < 1.0 - 1e-7)
        violation = torch.where(aniso, lower > sigma, violation)
        # Outside the open band the bounds pin P_coll to within 1e-7 of 0 or of 1.
        pinned = torch.where(upper <= 1e-7, torch.zeros_like(d), torch.ones_like(d))
        prob = torch.where(aniso, pinned, prob)
        idx = open_.nonzero(as_tuple=False)
        if idx.shape[0] > 0:
            bi, k, n, h = idx.unbind(1)
            p = self._quadrature(rel[bi, k, n, h], cov[bi, h, n], radius)
            violation = violation.clone()
            violation[bi, k, n, h] = p > sigma
            prob = prob.clone()
            prob[bi, k, n, h] = p
        return prob, violation
