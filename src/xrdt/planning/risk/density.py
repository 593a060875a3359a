"""DRA-MPPI's estimator: spatial Monte Carlo integration of the predicted density over the
robot disc, joint over people."""

from __future__ import annotations

import math

import torch

from xrdt.geometry import planar_norm
from xrdt.planning.risk.base import RiskEvaluator, RiskResult, _relative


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
            distance = planar_norm(_relative(positions, mean))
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
            gap = planar_norm(pts[:, None, :] - mu[None])  # (M, H)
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
