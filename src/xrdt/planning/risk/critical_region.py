"""Where an anisotropic Gaussian violates the chance constraint, tabulated once per σ.

For a person's position error e ~ N(0, Σ) and the collision disc of radius r, the collision
probability P(c) = P(‖c − e‖ < r) of the offset c (robot minus predicted mean) is the convolution
of the Gaussian with the disc's indicator: both are log-concave and even, so P is log-concave and
even, falls monotonically along every ray from c = 0, and the region {P > σ} is convex and
symmetric about Σ's axes. The decision P > σ is therefore a comparison of how far c lies along
its ray with where the ray leaves the region.

Coordinates (all normalised by r): α = a/r and β = b/a for Σ's major and minor stds a ≥ b, the
offset in Σ's eigenframe scaled as x = |c_u| / (1 + zα), y = |c_w| / (1 + zαβ) with
z = Φ⁻¹(1 − σ) (a strip's one-dimensional bound P ≤ Φ((r − |c_u|)/a) puts the region inside the
box |x|, |y| < 1, and a flat disc edge, α → 0, puts its boundary on it), ρ² = x² + y² and the
ray's direction t = y²/ρ² (the boundary is even in the ray's angle about both axes, so it is
smooth in t). The region is ρ² < q(α, β, t); q is tabulated on a grid of (log α, β, t) and
interpolated (bilinearly in (log α, β) once per person and step, then linearly in t per rollout).
Where the region is empty (P(0) ≤ σ) q is continued by the local model q = (P(0) − σ)/κ_t with
κ_t = −∂P/∂ρ² at ρ = 0 along the ray, negative there and joining the roots smoothly (tabulating
the boundary itself would put a square-root cusp where the region vanishes, as for the
isotropic table in analytic.py).

The table decides an entry only when ρ² is outside q ± `band`, twice the largest interpolation
error of its (log α, √β) cell against exact roots (at the centres of the t intervals and at
random points); entries inside the band, and
stds outside the grid (a < 10⁻³ r), are left to the caller's quadrature, so the decisions are the
quadrature's. Beyond α = 1/σ the region is empty for any β (P(0) ≤ 2/(√(2π) α) < σ).

Hand-written: no library tabulates this region; it replaces the per-(rollout, step, person)
quadrature that made HA-MPPI's step with eight people 3-5x slower than with two.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import torch
import torch.nn.functional as F
from scipy import special
from scipy.optimize.elementwise import find_root

from xrdt.diskcache import cached_array
from xrdt.planning.risk.base import _principal_stds

LOG_ALPHA_MIN = math.log(1e-3)
LOG_ALPHA_STEP = 0.12  # grid spacing in log α
BETAS = 25  # grid nodes in √β, β = b/a, over [0, 1] (√: the region changes fastest at β → 0)
TS = 17  # grid nodes in t over [0, 1]
BUILD_NODES = (
    10  # Gauss-Legendre nodes per piece for the table's probabilities (the runtime rule's)
)
CHECKS = TS - 1 + 4  # points per (log α, √β) cell at which its band is measured
Q_FLOOR = -0.5  # q below this is stored as this: far from any ρ² >= 0 either way


def supports(sigma: float) -> bool:
    """Whether the table covers σ: 0 < σ < 0.5 (z = Φ⁻¹(1 − σ) > 0 scales the coordinates; at
    σ ≥ 0.5 the region lies inside the disc and the box bound no longer brackets it)."""
    return 0.0 < float(sigma) < 0.5


def _alpha_max(sigma: float) -> float:
    return 1.0 / sigma


def _grid(sigma: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    hi = math.log(_alpha_max(sigma))
    n = math.ceil((hi - LOG_ALPHA_MIN) / LOG_ALPHA_STEP) + 1
    return np.linspace(LOG_ALPHA_MIN, hi, n), np.linspace(0.0, 1.0, BETAS), np.linspace(0, 1, TS)


def _probability(
    alpha: torch.Tensor, beta: torch.Tensor, t: torch.Tensor, q: torch.Tensor, z: float
) -> torch.Tensor:
    """P at scaled squared radius q along direction t for (α, β), r = 1 (float64)."""
    from xrdt.planning.risk.analytic import gaussian_disc_probability

    a = alpha
    b = (beta * alpha).clamp_min(1e-6 * alpha)
    rho = q.clamp_min(0.0).sqrt()
    rel = torch.stack(
        (rho * (1 + z * a) * (1 - t).clamp_min(0).sqrt(), rho * (1 + z * b) * t.sqrt()), -1
    )
    cov = torch.zeros(*rel.shape[:-1], 2, 2, dtype=rel.dtype)
    cov[..., 0, 0], cov[..., 1, 1] = a * a, b * b
    return gaussian_disc_probability(rel, cov, 1.0, BUILD_NODES)


def exact_q(alpha: np.ndarray, beta: np.ndarray, t: np.ndarray, sigma: float) -> np.ndarray:
    """q(α, β, t) by root finding (or the local model where the region is empty), floored at
    Q_FLOOR; arrays of one shape, float64."""
    z = float(special.ndtri(1.0 - sigma))
    al, be, tt = (torch.as_tensor(np.ravel(x), dtype=torch.float64) for x in (alpha, beta, t))
    zero = torch.zeros_like(al)
    p0 = _probability(al, be, tt, zero, z)
    # -dP/dq at q = 0 by Richardson extrapolation of two difference quotients.
    eps = 1e-3
    k1 = (p0 - _probability(al, be, tt, zero + eps, z)) / eps
    k2 = (p0 - _probability(al, be, tt, zero + 2 * eps, z)) / (2 * eps)
    kappa = (2 * k1 - k2).clamp_min(1e-300)
    local = (p0 - sigma) / kappa
    inside = (p0 > sigma).numpy()
    q = local.numpy().copy()
    if inside.any():
        # Chandrupatla's bracketing method (scipy), vectorised over the entries: f(0) > 0 where
        # the region is non-empty, and f(2.5) <= 0 always (outside the box |x|, |y| < 1).
        sel = [x[inside] for x in (al, be, tt)]

        def f(qq: np.ndarray, a_: np.ndarray, b_: np.ndarray, t_: np.ndarray) -> np.ndarray:
            a_t, b_t, t_t, q_t = (torch.as_tensor(x, dtype=torch.float64) for x in (a_, b_, t_, qq))
            return (_probability(a_t, b_t, t_t, q_t, z) - sigma).numpy()

        res = find_root(
            f,
            (np.zeros(int(inside.sum())), np.full(int(inside.sum()), 2.5)),
            args=tuple(x.numpy() for x in sel),
            tolerances={"xatol": 1e-8, "xrtol": 1e-8},
        )
        q[inside] = res.x
    q = np.maximum(q, Q_FLOOR)
    return q.reshape(np.shape(alpha))


def _interpolate_ab(
    table: torch.Tensor, log_alpha: torch.Tensor, root_beta: torch.Tensor, grid: tuple
) -> torch.Tensor:
    """Bilinear over (log α, √β) of every t column: table (TS, A, B) → (M, TS) for (M,)
    inputs."""
    la, be = grid[0], grid[1]
    gx = (root_beta - float(be[0])) / float(be[-1] - be[0]) * 2 - 1
    gy = (log_alpha - float(la[0])) / float(la[-1] - la[0]) * 2 - 1
    pts = torch.stack((gx, gy), -1).reshape(1, 1, -1, 2).to(table.dtype)
    out = F.grid_sample(
        table[None], pts, mode="bilinear", padding_mode="border", align_corners=True
    )
    return out[0, :, 0].transpose(0, 1)  # (M, TS)


def _interpolate_t(curves: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
    """Linear in t of per-row curves: curves (M, TS), t (M,) → (M,)."""
    pos = t.clamp(0, 1) * (TS - 1)
    i0 = pos.floor().long().clamp(0, TS - 2)
    f = pos - i0
    rows = torch.arange(curves.shape[0], device=curves.device)
    return curves[rows, i0] * (1 - f) + curves[rows, i0 + 1] * f


@lru_cache(maxsize=16)
def _tables(sigma: float) -> tuple[np.ndarray, np.ndarray]:
    """(q on the grid (TS, A, B), band per (log α, √β) cell (A − 1, B − 1)) for σ, float64, from
    the disk cache or built (~8 s)."""
    la, be, tt = _grid(sigma)
    shape = (len(tt), len(la), len(be))
    cells = (len(la) - 1, len(be) - 1)

    def build() -> np.ndarray:
        T, A, B = np.meshgrid(tt, np.exp(la), be**2, indexing="ij")
        q = exact_q(A, B, T, sigma)
        # The band of each (log α, √β) cell: twice the largest error at the centres of its t
        # intervals (where a linear interpolant's error peaks) and at random points in it.
        rng = np.random.default_rng(0)
        ga, gb = np.meshgrid(np.arange(cells[0]), np.arange(cells[1]), indexing="ij")
        ia, ib = np.repeat(ga.ravel(), CHECKS), np.repeat(gb.ravel(), CHECKS)
        centre = np.tile(np.arange(CHECKS) < TS - 1, cells[0] * cells[1])
        fa = np.where(centre, 0.5, rng.uniform(0, 1, ia.size))
        fb = np.where(centre, 0.5, rng.uniform(0, 1, ia.size))
        ct = np.where(centre, (np.tile(np.arange(CHECKS), cells[0] * cells[1]) + 0.5) / (TS - 1),
                      rng.uniform(0, 1, ia.size))  # fmt: skip
        cl = la[ia] + fa * (la[1] - la[0])
        cb = be[ib] + fb * (be[1] - be[0])
        exact = exact_q(np.exp(cl), cb**2, ct, sigma)
        curves = _interpolate_ab(
            torch.as_tensor(q), torch.as_tensor(cl), torch.as_tensor(cb), (la, be, tt)
        )
        err = np.abs(_interpolate_t(curves, torch.as_tensor(ct)).numpy() - exact)
        worst = np.zeros(cells)
        np.maximum.at(worst, (ia, ib), err)
        band = np.maximum(2.0 * worst, 1e-3)
        return np.concatenate((band.ravel(), q.ravel()))

    n_band = cells[0] * cells[1]
    flat = cached_array(
        "critical-region",
        {
            "sigma": sigma,
            "shape": list(shape),
            "step": LOG_ALPHA_STEP,
            "nodes": BUILD_NODES,
            "checks": CHECKS,
        },
        build,
        valid=lambda a: a.shape == (n_band + math.prod(shape),) and bool(np.isfinite(a).all()),
    )
    return flat[n_band:].reshape(shape), flat[:n_band].reshape(cells)


@dataclass
class CriticalRegion:
    """The tabulated region {P_coll > σ} for one σ on one device and dtype."""

    sigma: float
    table: torch.Tensor  # (TS, A, B)
    band: torch.Tensor  # (A - 1, B - 1) per (log α, √β) cell
    grid: tuple[np.ndarray, np.ndarray, np.ndarray]
    z: float

    @classmethod
    def build(cls, sigma: float, device: torch.device, dtype: torch.dtype) -> CriticalRegion:
        if not supports(sigma):
            raise ValueError(f"the critical-region table needs 0 < σ < 0.5, got σ = {sigma!r}")
        q, band = _tables(float(sigma))
        return cls(
            float(sigma),
            torch.as_tensor(q, dtype=dtype, device=device),
            torch.as_tensor(band, dtype=dtype, device=device),
            _grid(float(sigma)),
            float(special.ndtri(1.0 - sigma)),
        )

    def decide(
        self,
        positions: torch.Tensor,
        mean: torch.Tensor,
        cov: torch.Tensor,
        radius: float,
        distance: torch.Tensor,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Decisions for robot positions (B, K, N, 2), predicted means (B, H, N, 2) and
        covariances (B, H, N, 2, 2) at distances ‖position − mean‖ (B, K, N, H), B problems:
        (violated (B, K, N, H) bool, the flat indices into (B, K, N, H) of the entries the table
        leaves to the quadrature).

        Most entries lie outside the disc that holds the region (‖c‖² > (max_t q + band)·
        (r + za)², since the scaling divides by at most r + za) or inside the one it holds
        (‖c‖² < (min_t q − band)·(r + zb)²), which two comparisons with the distance decide;
        only the annulus between is looked up, as a flat list of entries."""
        B, K, N, H = distance.shape
        sxx, syy, sxy = cov[..., 0, 0], cov[..., 1, 1], cov[..., 0, 1]
        major, minor = _principal_stds(cov)
        a = major.transpose(1, 2).reshape(-1)  # (B N H,), step-major like (B, K, N, H)
        b = minor.transpose(1, 2).reshape(-1)
        r = float(radius)
        log_alpha = torch.log((a / r).clamp_min(1e-30))
        la = self.grid[0]
        bad = ~(log_alpha >= float(la[0]))  # too narrow for the grid (or NaN): quadrature
        empty = log_alpha > float(la[-1])  # too wide to violate at any offset
        root_beta = (b / a.clamp_min(1e-30)).sqrt()
        curves = _interpolate_ab(self.table, log_alpha, root_beta, self.grid)  # (B N H, TS)
        step = float(la[1] - la[0])
        cell_a = ((log_alpha - float(la[0])) / step).floor().clamp(0, len(la) - 2).long()
        nb = len(self.grid[1])
        cell_b = (root_beta * (nb - 1)).floor().clamp(0, nb - 2).long()
        band = self.band[cell_a, cell_b]  # (B N H,)
        su, sw = r + self.z * a, r + self.z * b
        r_out = ((curves.amax(-1) + band).clamp_min(0).sqrt() * su).reshape(B, 1, N, H)
        r_in = ((curves.amin(-1) - band).clamp_min(0).sqrt() * sw).reshape(B, 1, N, H)
        # Off the grid nothing is decided here: too wide never violates, too narrow is the
        # quadrature's.
        off = (bad | empty).reshape(B, 1, N, H)
        r_out = torch.where(off, torch.full_like(r_out, -1.0), r_out)
        r_in = torch.where(off, torch.full_like(r_in, -1.0), r_in)
        violated = distance < r_in
        near = (distance >= r_in) & (distance <= r_out)
        flat = near.reshape(-1).nonzero(as_tuple=True)[0]  # 1-D indices: cheap to gather with
        left = [self._bad_entries(bad, B, K, distance.device)] if bool(bad.any()) else []
        if flat.numel() > 0:
            nh = (flat // (K * N * H)) * (N * H) + flat % (N * H)  # b N H + n H + h
            kn = flat // H  # (b K + k) N + n
            ang = 0.5 * torch.atan2(2 * sxy, sxx - syy).transpose(1, 2).reshape(-1)
            cos, sin = torch.cos(ang), torch.sin(ang)
            # Per (step, person): the scaled axes and the band, gathered once per entry.
            axes = torch.stack((cos / su, sin / su, cos / sw, sin / sw, band), -1)
            ax = axes.index_select(0, nh)
            c = positions.reshape(-1, 2).index_select(0, kn) - mean.transpose(1, 2).reshape(
                -1, 2
            ).index_select(0, nh)  # (M, 2) robot minus person
            x = c[:, 0] * ax[:, 0] + c[:, 1] * ax[:, 1]  # scaled c_u, up to sign
            y = c[:, 1] * ax[:, 2] - c[:, 0] * ax[:, 3]
            y2 = y * y
            rho2 = x * x + y2
            pos = (y2 / rho2.clamp_min(1e-30)) * (TS - 1)
            i0 = pos.floor().clamp(0, TS - 2)
            f = pos - i0
            at = nh * TS + i0.long()
            table = curves.reshape(-1)
            q = torch.take(table, at) * (1 - f) + torch.take(table, at + 1) * f
            bd = ax[:, 4]
            violated = violated.contiguous()
            violated.view(-1)[flat] = rho2 < q - bd
            left.append(flat[(rho2 - q).abs() <= bd])
        undecided = torch.cat(left) if left else flat
        return violated, undecided

    @staticmethod
    def _bad_entries(bad: torch.Tensor, B: int, K: int, device: torch.device) -> torch.Tensor:
        """Flat (B, K, N, H) indices of every rollout at the (problem, step, person)s `bad`
        (B N H,)."""
        nh_all = bad.numel() // B
        bi, nh = bad.reshape(B, nh_all).nonzero(as_tuple=True)
        rows = bi[:, None] * K + torch.arange(K, device=device)[None]  # (M, K): b K + k
        return (rows * nh_all + nh[:, None]).reshape(-1)
