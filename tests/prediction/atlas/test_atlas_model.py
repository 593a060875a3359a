"""ATLAS the network: shapes, masks, TGXA, KV cache, encoders, int8, learning."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from atlas_helpers import B, T, batch, model, tiny

from xrdt.prediction.atlas.model import (
    ABLATIONS,
    ATLAS,
    ATLASBatch,
    ATLASConfig,
    ModalityEncoder,
    SceneAutoencoder,
    ablation_config,
    quantize_int8,
    tgxa_bias_init,
    upgrade_state_dict,
)


@pytest.mark.parametrize("name", list(ABLATIONS))
def test_shapes_of_every_ablation(name):
    torch.manual_seed(0)
    m = ATLAS(tiny(name)).eval()
    b = batch()
    assert m(b, torch.randn(B, 12, 3)).shape == (B, 12, 3)
    assert m.generate(b).shape == (B, 12, 3)
    assert m.generate(b, steps=5).shape == (B, 5, 3)
    with pytest.raises(ValueError, match="steps"):
        m.generate(b, steps=13)


def test_modality_switches_build_the_paper_rows():
    assert not hasattr(ATLAS(tiny("H")), "enc_p")
    assert hasattr(ATLAS(tiny("H+P")), "enc_p") and not hasattr(ATLAS(tiny("H+P")), "enc_c")
    cxa = ATLAS(tiny("H+P+C+G (CXA)"))
    tgxa = ATLAS(tiny("ATLAS (TGXA)"))
    assert cxa.fuse_g.bias is None and tgxa.fuse_g.bias is not None
    assert tgxa.fuse_g.bias.shape == (2, T, T)


def test_masked_inputs_do_not_matter():
    torch.manual_seed(0)
    m = model(tiny())
    b = batch()
    ref = m.generate(b)
    c = {k: v.clone() for k, v in b.items()}
    c["P"][~c["P_mask"]] = 1e3  # people that are not there
    c["G"][~c["G_mask"]] = -1e3  # gaze during blinks
    c["C"][~c["C_mask"]] = 7.0  # dropped scene frames
    torch.testing.assert_close(m.generate(c), ref)
    # and visible ones do
    c["G"][c["G_mask"]] += 1.0
    assert not torch.allclose(m.generate(c), ref)


def test_the_robot_stream_is_read_only_with_use_robot():
    """R (ours): a run with use_robot reads the robot's pose where R_mask says it is there and
    nothing else; a model without it ignores R; a mapping without R means no robot."""
    torch.manual_seed(0)
    b = batch()
    g = torch.Generator().manual_seed(9)
    b["R"], b["R_mask"] = torch.randn(B, T, 4, generator=g), torch.rand(B, T, generator=g) < 0.6
    plain = model(tiny())
    torch.testing.assert_close(plain.generate(b), plain.generate({**b, "R": b["R"] + 5.0}))
    m = model(tiny("ATLAS (TGXA) + R"))
    assert hasattr(m, "enc_r") and not hasattr(plain, "enc_r")
    ref = m.generate(b)
    c = {**b, "R": b["R"].clone()}
    c["R"][~c["R_mask"]] = 1e3  # no robot in those frames
    torch.testing.assert_close(m.generate(c), ref)
    c["R"][c["R_mask"]] += 1.0  # where it is
    assert not torch.allclose(m.generate(c), ref)
    none = {k: v for k, v in b.items() if k not in ("R", "R_mask")}
    nb = ATLASBatch.of(none)
    assert nb.R.shape == (B, T, 4) and not nb.R_mask.any()
    torch.testing.assert_close(m.generate(none), m.generate({**b, "R_mask": b["R_mask"] & False}))
    torch.testing.assert_close(m.generate(b, traced=True), ref, atol=1e-5, rtol=1e-5)


def test_no_gaze_at_all_is_finite_and_ignores_the_gaze_stream():
    torch.manual_seed(0)
    m = model(tiny())
    b = batch()
    b["G_mask"][:] = False
    out = m.generate(b)
    assert torch.isfinite(out).all()
    b["G"] = torch.randn_like(b["G"])
    torch.testing.assert_close(m.generate(b), out)


def test_tgxa_bias_is_a_gaussian_at_the_lag():
    b = tgxa_bias_init(heads=8, length=20, lag=10, width=3.0, amplitude=2.0)
    assert b.shape == (8, 20, 20)
    assert torch.equal(b[0], b[7])
    for i in range(10, 20):  # fused frame i attends most to the gaze 10 frames before
        assert int(b[0, i].argmax()) == i - 10
        assert b[0, i, i - 10] == pytest.approx(2.0)
    assert b[0, 15, 15 - 10 + 3] == pytest.approx(2.0 * np.exp(-0.5), rel=1e-6)  # σ = 3 frames
    m = ATLAS(tiny(tgxa_lag=10, tgxa_width=3.0))
    torch.testing.assert_close(m.fuse_g.bias.detach(), tgxa_bias_init(2, 20, 10, 3.0, 2.0))


def test_kv_cache_equals_recomputing_the_prefix():
    torch.manual_seed(1)
    for name in ("H", "ATLAS (TGXA)"):
        m = model(tiny(name, residual_output="none"))
        b = batch(1)
        torch.testing.assert_close(
            m.generate(b, use_cache=True), m.generate(b, use_cache=False), atol=1e-5, rtol=1e-5
        )
    m = model(ATLASConfig(d_model=64, heads=8, dropout=0.0))  # paper layout, smaller d
    b = batch(2)
    torch.testing.assert_close(
        m.generate(b, use_cache=True), m.generate(b, use_cache=False), atol=1e-5, rtol=1e-5
    )


def test_encoder_computes_what_torch_transformer_encoder_computes():
    """EncoderLayer is nn.TransformerEncoderLayer(norm_first, gelu); runs saved with torch's
    encoders load into it (upgrade_state_dict) and give the same outputs, padding included."""
    torch.manual_seed(0)
    cfg = ATLASConfig(d_model=32, heads=4, dropout=0.0, encoder_layers=2)
    layer = torch.nn.TransformerEncoderLayer(
        32, 4, 128, 0.0, activation="gelu", batch_first=True, norm_first=True
    )
    ref = torch.nn.TransformerEncoder(
        layer, 2, norm=torch.nn.LayerNorm(32), enable_nested_tensor=False
    ).eval()
    for p in ref.parameters():  # LayerNorms start at (1, 0): make every tensor count
        torch.nn.init.normal_(p, std=0.3)
    legacy = {f"enc_h.encoder.{k}": v for k, v in ref.state_dict().items()}
    ours = ModalityEncoder(cfg).eval()
    ours.load_state_dict({k[len("enc_h.") :]: v for k, v in upgrade_state_dict(legacy).items()})
    x = torch.randn(B, T, 32)
    pad = torch.rand(B, T) < 0.3
    pad[:, 0] = False
    with torch.no_grad():
        expect = ref(x + ours.pe, src_key_padding_mask=pad)
        torch.testing.assert_close(ours(x, pad), expect, atol=1e-5, rtol=1e-5)


def _legacy(state: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """The state dict layout of earlier versions: separate q, k, v projections everywhere."""
    out = {}
    for k, v in state.items():
        if ".qkv." in k:
            for name, part in zip("qkv", v.chunk(3), strict=True):
                out[k.replace(".qkv.", f".{name}.")] = part
        elif ".kv." in k:
            for name, part in zip("kv", v.chunk(2), strict=True):
                out[k.replace(".kv.", f".{name}.")] = part
        else:
            out[k] = v
    return out


def test_runs_saved_with_separate_projections_load_and_predict_the_same():
    torch.manual_seed(3)
    cfg = tiny()
    m = model(cfg)
    old = _legacy({k: v for k, v in m.state_dict().items() if ".enc_" not in k})
    old = {k: v for k, v in old.items() if not k.startswith("enc_")}  # decoder and fusion only
    assert any(".k.weight" in k for k in old) and not any(".qkv." in k for k in old)
    fresh = ATLAS(cfg).eval()
    fresh.load_state_dict(
        {**old, **{k: v for k, v in m.state_dict().items() if k.startswith("enc_")}}
    )
    b = batch(4)
    torch.testing.assert_close(fresh.generate(b), m.generate(b), atol=0, rtol=0)
    assert upgrade_state_dict(m.state_dict()).keys() == m.state_dict().keys()


def test_the_traced_decoder_step_gives_the_same_numbers():
    """generate(traced=True) runs steps 2..T through a TorchScript trace of one decoder step: the
    same output as the eager loop for every residual form, any number of steps, a batch size
    other than the one it was traced at, and the int8 copy; the trace is not part of the
    weights, and training mode keeps the eager loop."""
    torch.manual_seed(2)
    for residual in ("position", "velocity", "none"):
        m = model(tiny(residual_output=residual))
        for seed in (1, 2):  # the second call reuses the first call's trace
            b = batch(seed)
            torch.testing.assert_close(m.generate(b, traced=True), m.generate(b), atol=0, rtol=0)
        small = {k: v[:2] for k, v in batch(3).items()}  # one trace serves every batch size
        torch.testing.assert_close(m.generate(small, steps=5, traced=True), m.generate(small, 5))
        assert len(m.__dict__["_traces"]) == 1
        assert m.generate(small, steps=1, traced=True).shape == (2, 1, 3)
    assert set(m.state_dict()) == set(model(tiny(residual_output="none")).state_dict())
    q = quantize_int8(m)  # a model with traces quantises, and its copy traces its own
    b = batch(4)
    torch.testing.assert_close(q.generate(b, traced=True), q.generate(b), atol=0, rtol=0)
    m.clear_traces()
    torch.testing.assert_close(m.generate(b, traced=True), m.generate(b), atol=0, rtol=0)
    m.train()
    with torch.no_grad():
        torch.testing.assert_close(m.generate(b, traced=True), m.rollout(b), atol=0, rtol=0)
    with pytest.raises(ValueError, match="steps"):
        m.eval().generate(b, steps=0, traced=True)


@pytest.mark.parametrize("k", [2, 4])
def test_k_frames_per_decoder_token(k):
    """frames_per_token k: T_pred / k decoder calls of k frames each; the cached, uncached,
    traced and teacher-forced paths agree; any number of steps; an untrained model (zero output
    layer) keeps its prior — stands still (position) or extrapolates the last displacement
    (velocity), the same prediction as k = 1, so the start token holds the observed poses
    (the velocity prior of k > 1 reads the last two of them)."""
    torch.manual_seed(3)
    b = batch(7)
    for residual in ("position", "velocity", "none"):
        m = model(tiny(residual_output=residual, frames_per_token=k))
        assert m.pe_dec.shape[0] == 12 // k and m.head[-1].out_features == 3 * k
        gen = m.generate(b)
        assert gen.shape == (B, 12, 3)
        torch.testing.assert_close(m.generate(b, use_cache=False), gen, atol=1e-5, rtol=1e-5)
        # the trace agrees to float rounding here (measured ≤ 8e-6 at k = 2; 0 at k = 1 and 4)
        torch.testing.assert_close(m.generate(b, traced=True), gen, atol=1e-4, rtol=1e-5)
        torch.testing.assert_close(m(b, gen), gen, atol=1e-5, rtol=1e-5)
        torch.testing.assert_close(
            m.generate(b, steps=5, traced=True), gen[:, :5], atol=1e-4, rtol=1e-5
        )
        assert m.generate(b, steps=1).shape == (B, 1, 3)
    torch.manual_seed(4)
    for residual in ("position", "velocity"):
        one, many = (
            ATLAS(tiny(residual_output=residual)),
            ATLAS(tiny(residual_output=residual, frames_per_token=k)),
        )
        for m in (one, many):  # some normalisation, so that the units matter
            m.set_normalisation(
                torch.tensor([0.5, 0.1, 0.0]),
                torch.tensor([2.0, 0.5, 0.3]),
                torch.tensor([0.1, 0.0, 0.02]),
                torch.tensor([0.2, 0.1, 0.05]),
            )
        torch.testing.assert_close(many.eval().generate(b), one.eval().generate(b))
    with pytest.raises(ValueError, match="frames_per_token 5 must divide pred"):
        tiny(frames_per_token=5)
    with pytest.raises(ValueError, match="at most obs"):
        ATLASConfig(obs=4, pred=40, frames_per_token=8)


def test_int8_copy_quantises_every_linear_and_stays_close():
    torch.manual_seed(0)
    m = model(ATLASConfig(d_model=64, heads=8, dropout=0.0, pred=12))
    q = quantize_int8(m)
    kinds = {type(x) for x in q.modules()}
    assert torch.nn.Linear not in kinds  # the encoders' attention too
    assert any(type(x) is torch.nn.Linear for x in m.modules())  # the original is untouched
    b = batch(5)
    ref, out = m.generate(b), q.generate(b)
    assert not torch.equal(out, ref)
    assert float((out - ref).abs().max()) < 0.05 * float(ref.abs().max())
    with pytest.raises(ValueError, match="CPU only"):  # e.g. a model already on a GPU
        quantize_int8(ATLAS(tiny()).to("meta"))


@pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA GPU")
def test_generate_on_cuda_matches_the_cpu():
    torch.manual_seed(0)
    m = model(tiny())
    b = batch(6)
    ref = m.generate(b)
    out = m.to("cuda").generate({k: v.cuda() for k, v in b.items()})
    torch.testing.assert_close(out.cpu(), ref, atol=1e-4, rtol=1e-4)


def test_teacher_forcing_matches_generation_on_its_own_outputs():
    torch.manual_seed(0)
    m = model(tiny())
    b = batch()
    gen = m.generate(b)
    torch.testing.assert_close(m(b, gen), gen, atol=1e-5, rtol=1e-5)


def test_tiny_model_overfits_a_tiny_dataset():
    torch.manual_seed(0)
    cfg = tiny()
    m = ATLAS(cfg)
    b = batch()
    target = torch.cumsum(torch.randn(B, 12, 3) * 0.3, 1)
    opt = torch.optim.Adam(m.parameters(), lr=3e-3)
    losses = []
    for _ in range(150):  # measured: the loss falls below 1/500 of its first value by then
        loss = torch.nn.functional.mse_loss(m(b, target), target)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(float(loss.detach()))
    assert losses[-1] < losses[0] / 100


def test_scene_autoencoder_round_trip_and_errors():
    ae = SceneAutoencoder(classes=6, height=16, width=24, code=8)
    seg = torch.randint(0, 6, (5, 16, 24))
    assert ae(seg).shape == (5, 6, 16, 24) and ae.encode(seg).shape == (5, 8)
    assert ae.encode(torch.randint(0, 6, (2, 32, 48))).shape == (2, 8)  # resized
    with pytest.raises(ValueError, match="classes"):
        ae.encode(torch.full((1, 16, 24), 9))
    with pytest.raises(ValueError, match="multiples of 8"):
        SceneAutoencoder(height=20)


def test_config_errors_are_clear():
    with pytest.raises(ValueError, match="divisible"):
        ATLASConfig(d_model=100, heads=8)
    with pytest.raises(ValueError, match="unknown ablation"):
        ablation_config("H+X")
