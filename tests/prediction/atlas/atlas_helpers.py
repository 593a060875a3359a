"""Small ATLAS models and batches shared by the ATLAS tests."""

from __future__ import annotations

import torch

from xrdt.prediction.atlas.model import (
    ATLAS,
    ATLASConfig,
    ablation_config,
)

B, T, M = 3, 20, 4


def tiny(name: str = "ATLAS (TGXA)", **kw) -> ATLASConfig:
    return ablation_config(name, **{"d_model": 16, "heads": 2, "dropout": 0.0, "pred": 12, **kw})


def model(cfg: ATLASConfig) -> ATLAS:
    """An eval-mode model whose output layer is random (it starts at zero: "stand still")."""
    m = ATLAS(cfg).eval()
    torch.nn.init.normal_(m.head[-1].weight, std=0.2)
    return m


def batch(seed: int = 0) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    return {
        "H": torch.randn(B, T, 3, generator=g),
        "P": torch.randn(B, T, M, 34, generator=g),
        "P_mask": torch.rand(B, T, M, generator=g) < 0.4,
        "C": torch.randn(B, T, 32, generator=g),
        "C_mask": torch.rand(B, T, generator=g) < 0.8,
        "G": torch.randn(B, T, 2, generator=g),
        "G_mask": torch.rand(B, T, generator=g) < 0.7,
    }
