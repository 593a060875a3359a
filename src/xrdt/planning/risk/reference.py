"""Slow reference probabilities for checking the evaluators (tests, benchmarks)."""

from __future__ import annotations

import math

import numpy as np
import torch

from xrdt.planning.risk.base import _cov_factor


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
    # ‖rel − Lz‖² = ‖rel‖² − 2 (Lᵀrel)·z + zᵀ(LᵀL)z: a quadratic in z with six coefficients per
    # query, so every query's squared distances are one product with the same (6, M) basis of z
    # (3x faster than forming Lz per query; the same samples).
    z0, z1 = z[:, 0], z[:, 1]
    basis = torch.stack((torch.ones_like(z0), z0, z1, z0 * z0, z0 * z1, z1 * z1))  # (6, M)
    Lt = L.transpose(-1, -2)
    G = Lt @ L
    w = (Lt @ rel[..., None])[..., 0]
    coef = torch.stack(
        ((rel * rel).sum(-1), -2 * w[:, 0], -2 * w[:, 1], G[:, 0, 0], 2 * G[:, 0, 1], G[:, 1, 1]),
        -1,
    )  # (A, 6)
    out = torch.empty(rel.shape[0], dtype=torch.float64)
    r2 = float(radius) ** 2
    for s in range(0, rel.shape[0], chunk):
        out[s : s + chunk] = ((coef[s : s + chunk] @ basis) < r2).to(torch.float64).mean(-1)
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
