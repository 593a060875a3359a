"""An anchor for the planner benchmark: one MPPI step of the same size as HA-MPPI's, written as
one function and compiled with torch.compile into a few fused kernels.

What it does per step, for K samples, N steps and H people: draw the noise, perturb and clamp
the nominal controls, roll out a unicycle (exact arcs), cost the distance to the goal, the
control effort, a Gaussian proximity to each person's predicted mean and the chance constraint
as an exact isotropic test (d < d*(s) with the critical distances precomputed for the step's Σ,
as HA-MPPI's analytic evaluator decides), then weight the samples and update the controls.
No families of structured samples, walls, lanes or passages: the arithmetic of the step without
its per-operation dispatch, which is what the ratio to it measures.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

import torch


def _step(
    u: torch.Tensor,
    noise: torch.Tensor,
    std: torch.Tensor,
    state: torch.Tensor,
    goal: torch.Tensor,
    people: torch.Tensor,
    dstar: torch.Tensor,
    dt: float,
    lam: float,
) -> torch.Tensor:
    """u (N, 2), noise (K, N, 2), people (H, N, 2), dstar (N, H) -> the updated u (N, 2)."""
    a = u + noise * std
    v = a[..., 0].clamp(-0.5, 1.0)
    w = a[..., 1].clamp(-1.5, 1.5)
    dyaw = w * dt
    yaw = state[2] + torch.cumsum(dyaw, 1)
    mid = yaw - 0.5 * dyaw
    chord = v * dt * torch.sinc(dyaw / (2 * math.pi))
    x = state[0] + torch.cumsum(chord * torch.cos(mid), 1)
    y = state[1] + torch.cumsum(chord * torch.sin(mid), 1)
    cost = torch.hypot(x - goal[0], y - goal[1]) + 0.05 * w * w
    dx = x[:, :, None] - people[:, :, 0].T[None]
    dy = y[:, :, None] - people[:, :, 1].T[None]
    d = torch.sqrt(dx * dx + dy * dy)  # (K, N, H)
    cost = cost + (10.0 * torch.exp(-0.5 * (d / 0.5) ** 2)).sum(-1)
    cost = cost + 1000.0 * (d < dstar[None]).sum(-1)
    total = cost.sum(1)
    weights = torch.softmax(-(total - total.min()) / lam, 0)
    applied = torch.stack((v, w), -1)
    return (weights[:, None, None] * applied).sum(0)


class FusedProbe:
    """`step()` runs one fused step (noise drawn inside the timing, as a planner draws it)."""

    def __init__(self, K: int, N: int, people: torch.Tensor, dstar: torch.Tensor) -> None:
        self.K, self.N = K, N
        self.gen = torch.Generator().manual_seed(0)
        self.u = torch.zeros(N, 2)
        self.u[:, 0] = 0.5
        self.args: tuple[Any, ...] = (
            torch.tensor([0.3, 0.5]), torch.zeros(3), torch.tensor([12.0, 0.0]),
            people[:, :N, :2].float().contiguous(), dstar.float(), 0.1, 1.0,
        )  # fmt: skip
        self.fn: Callable[..., torch.Tensor] = torch.compile(_step, dynamic=False)
        t0 = time.perf_counter()
        self.step()
        self.compile_s = time.perf_counter() - t0

    def step(self) -> torch.Tensor:
        noise = torch.randn(self.K, self.N, 2, generator=self.gen)
        std, state, goal, people, dstar, dt, lam = self.args
        self.u = self.fn(self.u, noise, std, state, goal, people, dstar, dt, lam)
        return self.u


def probe_for(K: int, N: int, prediction: Any, radius: float, sigma: float) -> FusedProbe:
    """A probe of size (K, N) on a prediction's means and the critical distances of its Σ."""
    from xrdt.planning.risk.analytic import AnalyticRisk

    mean, cov = prediction.validated(N, dtype=torch.float32, device="cpu")
    dstar = AnalyticRisk().critical_of(cov[None], radius, sigma)[0, 0]  # (N, H)
    return FusedProbe(K, N, mean, dstar)
