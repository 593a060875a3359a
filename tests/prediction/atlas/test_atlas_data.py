"""ATLAS inputs: ETH/UCY frames and window tensors."""

from __future__ import annotations

import numpy as np
import pytest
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
        R=torch.randn(n, T, 4),
        R_mask=torch.ones(n, T, dtype=torch.bool),
        target=torch.randn(n, 12, 3),
    )
    assert len(wt.subset(4)) == 4 and len(wt.subset(40)) == n
    b, target = wt.batch(slice(0, 3))
    assert b.H.shape == (3, T, 3) and target.shape == (3, 12, 3) and len(b) == 3
    assert len(WindowTensors.concat([wt, wt])) == 2 * n


def test_window_tensors_are_a_dataset_normalised_like_training():
    """The one model-ready container: a DataLoader over it gives ATLASBatch inputs normalised
    exactly as `Normaliser.normalise` (P included), and the targets."""
    from torch.utils.data import DataLoader

    from xrdt.data.windows import Normaliser, WindowSet

    rng = np.random.default_rng(1)
    n, obs, pred, m = 7, 5, 6, 3
    raw = WindowSet(
        H=rng.normal(size=(n, obs, 3)),
        P=rng.uniform(0, 640, (n, obs, m, 17, 2)),
        P_mask=rng.random((n, obs, m)) < 0.7,
        C=rng.integers(-1, 4, (n, obs)),
        G=rng.uniform(0, 480, (n, obs, 2)),
        G_mask=rng.random((n, obs)) < 0.8,
        target=rng.normal(size=(n, pred, 3)),
        start=np.arange(n),
    )
    norm = Normaliser.fit(raw)
    codes = rng.normal(size=(4, 8)).astype(np.float32)
    wt = WindowTensors.from_windows(raw, norm, codes, 8)
    want = norm.normalise(raw)
    loader = DataLoader(wt, batch_size=3, collate_fn=WindowTensors.collate)
    b, target = next(iter(loader))
    assert b.P.shape == (3, obs, m, 34) and target.shape == (3, pred, 3)
    np.testing.assert_allclose(b.H.numpy(), want.H[:3], rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(b.P.numpy(), want.P[:3].reshape(3, obs, m, 34), rtol=1e-5, atol=1e-5)
    assert not np.allclose(b.P.numpy(), raw.P[:3].reshape(3, obs, m, 34))  # P is normalised
    np.testing.assert_allclose(target.numpy(), want.target[:3], rtol=1e-5, atol=1e-6)
    # Scene codes sit where a frame was matched; C_mask is False (and C zero) elsewhere.
    assert torch.equal(b.C_mask, torch.as_tensor(raw.C[:3] >= 0))
    np.testing.assert_allclose(b.C[b.C_mask].numpy(), codes[raw.C[:3][raw.C[:3] >= 0]])
    assert not b.C[~b.C_mask].any()
    # The DataLoader's batches are the same as the training loop's `batch`.
    b2, t2 = wt.batch(slice(0, 3))
    assert torch.equal(b2.P, b.P) and torch.equal(t2, target)
    assert sum(len(t) for _, t in loader) == n
    with pytest.raises(IndexError, match="out of range"):
        wt[n]
    # Without scene codes the C stream is absent.
    assert not WindowTensors.from_windows(raw, norm, None, 8).C_mask.any()
