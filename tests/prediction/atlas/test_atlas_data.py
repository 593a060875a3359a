"""ATLAS inputs: ETH/UCY frames and window tensors."""

from __future__ import annotations

import numpy as np
import torch
from atlas_helpers import M, T

from xrdt.prediction.atlas.data import WindowTensors, ethucy_to_world, ethucy_windows


def test_ethucy_windows_frame_round_trip():
    rng = np.random.default_rng(0)
    A = 6
    start = rng.uniform(-5, 5, (A, 1, 2))
    v = rng.normal(0, 0.5, (A, 1, 2))
    full = start + v * np.arange(20)[None, :, None] + rng.normal(0, 0.02, (A, 20, 2))
    obs, fut = full[:, :8], full[:, 8:]
    nb = np.full((A, 3, 8, 2), np.nan)
    nb[:, :2] = rng.normal(0, 2, (A, 2, 8, 2))
    w = ethucy_windows(obs, fut, nb, max_people=8)
    assert w.H.shape == (A, 8, 3) and w.P.shape == (A, 8, 8, 2, 2)
    assert w.P_mask[:, :, :2].all() and not w.P_mask[:, :, 2:].any()
    np.testing.assert_allclose(ethucy_to_world(w.target, obs), fut, atol=1e-9)
    # The last displacement points straight ahead in the agent's frame.
    assert (w.H[:, -1, 0] > 0).all() and np.allclose(w.H[:, -1, 1], 0, atol=1e-9)


def test_window_tensors_subset_and_batch():
    n = 10
    wt = WindowTensors(
        H=torch.randn(n, T, 3),
        P=torch.randn(n, T, M, 34),
        P_mask=torch.ones(n, T, M, dtype=torch.bool),
        C=torch.randn(n, T, 32),
        C_mask=torch.ones(n, T, dtype=torch.bool),
        G=torch.randn(n, T, 2),
        G_mask=torch.ones(n, T, dtype=torch.bool),
        target=torch.randn(n, 12, 3),
    )
    assert len(wt.subset(4)) == 4 and len(wt.subset(40)) == n
    b, target = wt.batch(slice(0, 3))
    assert b.H.shape == (3, T, 3) and target.shape == (3, 12, 3) and len(b) == 3
    assert len(WindowTensors.concat([wt, wt])) == 2 * n
