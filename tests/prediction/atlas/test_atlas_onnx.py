"""ATLAS on ONNX Runtime (`OnnxATLAS`): the same rollout as torch, int8 close to it, errors."""

from __future__ import annotations

import sys

import pytest
import torch
from atlas_helpers import B, T, batch, model, tiny

from xrdt.prediction.atlas.model import ABLATIONS, ATLAS, quantize_int8
from xrdt.prediction.atlas.onnxrt import OnnxATLAS, cached_onnx, onnx_available

pytestmark = pytest.mark.skipif(
    not onnx_available(), reason="onnxruntime is not installed (extra `onnx`; make test adds it)"
)


@pytest.mark.parametrize("name", list(ABLATIONS))
def test_every_ablation_predicts_as_torch(name):
    torch.manual_seed(0)
    m = model(tiny(name))
    b = batch(1)
    o = OnnxATLAS(m, int8=False)
    ref = m.generate(b)
    torch.testing.assert_close(o.generate(b), ref, atol=2e-5, rtol=1e-5)
    torch.testing.assert_close(o.generate(b, steps=5), ref[:, :5], atol=2e-5, rtol=1e-5)


@pytest.mark.parametrize("k", [1, 4])
@pytest.mark.parametrize("residual", ["position", "velocity", "none"])
def test_frames_per_token_and_residuals_and_any_batch(k, residual):
    """The graphs take any batch and number of people in view (exported with 2 and 2), every k
    and residual form; steps that end inside a token."""
    torch.manual_seed(1)
    m = model(tiny(residual_output=residual, frames_per_token=k))
    o = OnnxATLAS(m, int8=False)
    for n in (1, B):
        b = {key: v[:n] for key, v in batch(2).items()}
        ref = m.generate(b)
        assert o.generate(b).shape == (n, 12, 3)
        torch.testing.assert_close(o.generate(b), ref, atol=5e-5, rtol=1e-5)
        torch.testing.assert_close(o.generate(b, steps=7), ref[:, :7], atol=5e-5, rtol=1e-5)
    wide = batch(3)
    wide["P"] = torch.randn(B, T, 9, 34)
    wide["P_mask"] = torch.rand(B, T, 9) < 0.5
    torch.testing.assert_close(o.generate(wide), m.generate(wide), atol=5e-5, rtol=1e-5)


def test_the_robot_stream_reaches_the_graph():
    torch.manual_seed(2)
    m = model(tiny("ATLAS (TGXA)", use_robot=True))
    o = OnnxATLAS(m, int8=False)
    b = batch(4)
    b["R"], b["R_mask"] = torch.randn(B, T, 4), torch.rand(B, T) < 0.7
    torch.testing.assert_close(o.generate(b), m.generate(b), atol=2e-5, rtol=1e-5)
    moved = dict(b, R=b["R"] + 1.0)
    assert not torch.allclose(o.generate(moved), o.generate(b))
    torch.testing.assert_close(o.generate(moved), m.generate(moved), atol=2e-5, rtol=1e-5)


def test_int8_is_close_to_the_float_model():
    """onnxruntime's dynamic int8 deviates from float32 about as much as torch's does (its
    weights keep 7 bits, `reduce_range`: measured 1.5× torch's here)."""
    torch.manual_seed(3)
    m = model(tiny(d_model=64, heads=4, residual_output="position"))
    b = batch(5)
    ref = m.generate(b)
    dev = (OnnxATLAS(m).generate(b) - ref).abs().max().item()
    dev_torch = (quantize_int8(m).generate(b) - ref).abs().max().item()
    assert 0 < dev < 3 * dev_torch, (dev, dev_torch)


def test_the_model_is_left_as_it_was_and_snapshotted():
    torch.manual_seed(4)
    m = model(tiny())
    m.train()
    before = {k: v.clone() for k, v in m.state_dict().items()}
    o = OnnxATLAS(m, int8=False)
    assert m.training
    for k, v in m.state_dict().items():
        torch.testing.assert_close(v, before[k], atol=0, rtol=0)
    b = batch(6)
    m.eval()
    ref = m.generate(b)
    with torch.no_grad():
        torch.nn.init.normal_(m.head[-1].weight, std=0.5)  # later changes: not seen
    torch.testing.assert_close(o.generate(b), ref, atol=2e-5, rtol=1e-5)


def test_errors_name_the_problem(monkeypatch):
    m = ATLAS(tiny()).eval()
    o = OnnxATLAS(m, int8=False)
    with pytest.raises(ValueError, match=r"steps must be in 1\.\.12"):
        o.generate(batch(), steps=13)
    with pytest.raises(ValueError, match="ATLAS inputs lack G"):
        o.generate({k: v for k, v in batch().items() if k != "G"})
    with pytest.raises(ValueError, match="runs on the CPU"):
        OnnxATLAS(ATLAS(tiny()).to("meta"))
    monkeypatch.setitem(sys.modules, "onnxruntime", None)  # not installed
    with pytest.raises(ImportError, match=r"extra: pip install 'xrdt\[onnx\]'"):
        OnnxATLAS(m)


def test_the_live_predictor_atlas_onnx_predicts_as_atlas():
    """`--predictor atlas-onnx` (the registry's line, the shipped model): fed the same simulated
    headset frames, it predicts what `atlas` predicts; int8 within a few cm; bad options named."""
    import numpy as np

    from xrdt.experiments.predictors import LIVE_PREDICTORS, LiveSetup
    from xrdt.prediction.atlas.predictor import ATLASPredictor
    from xrdt.sim.pedestrians import SocialForceCrowd
    from xrdt.sim.scenario import load_scenario

    trial = load_scenario("corridor").sample(0, 2)
    setup = LiveSetup("corridor", trial, 0)
    torch_pred, sensors = LIVE_PREDICTORS.get("atlas").build(setup)
    onnx_pred, _ = LIVE_PREDICTORS.get("atlas-onnx").build(setup)
    assert onnx_pred.backend == "onnx" and torch_pred.backend == "torch"
    # one export per process for the same weights (a bench builds a predictor per trial)
    assert LIVE_PREDICTORS.get("atlas-onnx").build(setup)[0].model is onnx_pred.model
    int8 = ATLASPredictor(onnx_pred.run, int8=True, backend="onnx")
    crowd = SocialForceCrowd(trial.walkers, trial.world)
    robot = (float(trial.start[0]), float(trial.start[1]), 0.3)
    for k in range(25):
        frames = sensors(crowd, robot)
        for p in (torch_pred, onnx_pred, int8):
            p.observe(0.1 * k, {}, ego=frames)
        crowd.step(0.1, robot_pos=np.asarray(robot[:2]))
    ref = np.asarray(torch_pred.predict(40, 0.1).mean)
    assert ref.shape == (2, 40, 2)
    np.testing.assert_allclose(np.asarray(onnx_pred.predict(40, 0.1).mean), ref, atol=1e-4)
    dev = np.linalg.norm(np.asarray(int8.predict(40, 0.1).mean) - ref, axis=-1)
    assert dev.max() < 0.1, dev.max()
    with pytest.raises(ValueError, match="backend must be one of torch, onnx, got 'tensorrt'"):
        ATLASPredictor(onnx_pred.run, backend="tensorrt")
    with pytest.raises(ValueError, match="ONNX Runtime backend runs on the CPU only"):
        ATLASPredictor(onnx_pred.run, device="cuda", backend="onnx")


def test_cached_exports_follow_the_weights():
    torch.manual_seed(5)
    m = model(tiny())
    a = cached_onnx(m, int8=False)
    assert cached_onnx(m, int8=False) is a and cached_onnx(m, int8=True) is not a
    with torch.no_grad():
        torch.nn.init.normal_(m.head[-1].weight, std=0.5)
    b = cached_onnx(m, int8=False)
    assert b is not a
    torch.testing.assert_close(b.generate(batch(7)), m.generate(batch(7)), atol=5e-5, rtol=1e-5)
