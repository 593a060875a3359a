"""The paper's estimator (Algorithm 1): Monte Carlo over the prediction residuals."""

from __future__ import annotations

import torch

from xrdt.geometry import planar_norm
from xrdt.planning.risk.base import RiskEvaluator, RiskResult, _cov_factor, _relative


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
        emax = planar_norm(e).amax(dim=-1)  # (N, H)
        d = distance if distance is not None else planar_norm(rel)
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
