"""What every chance-constraint evaluator shares: its result, its interface and the geometry
helpers (robot-minus-person offsets, isotropy test, Cholesky factor of a 2×2 Σ)."""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import torch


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
    """Robot minus person positions: positions (K, N, 2), mean (H, N, 2) -> (K, N, H, 2); with
    a leading batch, (B, K, N, 2) and (B, H, N, 2) -> (B, K, N, H, 2)."""
    if positions.dim() == 4:
        return positions[:, :, :, None, :] - mean.permute(0, 2, 1, 3)[:, None]
    return positions[:, :, None, :] - mean.permute(1, 0, 2)[None]


def _is_isotropic(cov: torch.Tensor, rtol: float = 1e-6) -> torch.Tensor:
    """(H, N) bool: Σ = s² I to relative tolerance."""
    sxx, syy, sxy = cov[..., 0, 0], cov[..., 1, 1], cov[..., 0, 1]
    scale = (sxx + syy).clamp_min(1e-30)
    return ((sxx - syy).abs() <= rtol * scale) & (sxy.abs() <= rtol * scale)


def _principal_stds(cov: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Major and minor standard deviations (...,) of 2×2 covariances (..., 2, 2); the minor
    variance is det Σ / λ_major (no cancellation), never above the major one."""
    sxx, syy, sxy = cov[..., 0, 0], cov[..., 1, 1], cov[..., 0, 1]
    lam = (0.5 * (sxx + syy) + torch.sqrt((0.5 * (sxx - syy)) ** 2 + sxy**2)).clamp_min(0)
    lam_minor = torch.minimum((sxx * syy - sxy * sxy).clamp_min(0) / lam.clamp_min(1e-30), lam)
    return lam.sqrt(), lam_minor.sqrt()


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
        """`evaluate` for B problems at once: positions (B, K, N, 2), mean (B, H, N, 2), cov
        (B, H, N, 2, 2) or None, distance (B, K, N, H) or None; the result's tensors carry the
        leading B. isotropic: True when the caller knows every Σ is s²I (the planner tests the
        step's prediction once, outside its scoring of the rollouts), None: the evaluator may test;
        critical: what an evaluator with critical distances (AnalyticRisk) compares with.
        This default evaluates each problem in turn; an evaluator whose operations take the
        batch at once overrides it (AnalyticRisk)."""
        parts = [
            self.evaluate(
                positions[b],
                mean[b],
                None if cov is None else cov[b],
                radius,
                sigma,
                need_probability=need_probability,
                distance=None if distance is None else distance[b],
            )
            for b in range(positions.shape[0])
        ]
        prob = None if parts[0].probability is None else torch.stack([p.probability for p in parts])  # type: ignore[misc]
        joint = None if parts[0].joint is None else torch.stack([p.joint for p in parts])  # type: ignore[misc]
        return RiskResult(prob, torch.stack([p.violation for p in parts]), joint)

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
