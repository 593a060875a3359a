"""ATLAS: shapes, masks, TGXA initialisation, KV cache, learning, artifact round trip, Σ_h(t)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from xrdt.prediction.atlas.data import WindowTensors, ethucy_to_world, ethucy_windows
from xrdt.prediction.atlas.model import (
    ABLATIONS,
    ATLAS,
    ATLASConfig,
    ModalityEncoder,
    SceneAutoencoder,
    ablation_config,
    quantize_int8,
    tgxa_bias_init,
    upgrade_state_dict,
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
    for _ in range(300):
        loss = torch.nn.functional.mse_loss(m(b, target), target)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(float(loss.detach()))
    assert losses[-1] < losses[0] / 10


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
    assert wt.batch(slice(0, 3))["H"].shape == (3, T, 3)
    assert len(WindowTensors.concat([wt, wt])) == 2 * n


# ------------------------------------------------------------------ training on sessions
@pytest.fixture(scope="module")
def sessions(tmp_path_factory):
    from xrdt.data.splits import split_sessions, write_manifest
    from xrdt.sim.synthetic import SynthConfig, generate_session

    folder = tmp_path_factory.mktemp("atlas_sessions")
    cfg = SynthConfig(session_minutes=0.6, scenarios=["corridor", "t_junction"])
    ids = [f"s{i}" for i in range(5)]
    for i, sid in enumerate(ids):
        generate_session(folder / f"{sid}.mcap", sid, cfg, seed=i)
    write_manifest(folder / "splits.json", split_sessions(ids, (0.6, 0.2, 0.2), seed=0), 0)
    return folder


@pytest.fixture(scope="module")
def trained(sessions, tmp_path_factory):
    from xrdt.prediction.atlas.config import AutoencoderConfig, TrainConfig
    from xrdt.prediction.atlas.data import prepare
    from xrdt.prediction.atlas.train import train

    cfg = TrainConfig(
        model=ablation_config("ATLAS (TGXA)", d_model=16, heads=2, dropout=0.0),
        autoencoder=AutoencoderConfig(epochs=1, frames_per_session=50),
        epochs=3,
        batch_size=16,
        lr=2e-3,
        stride=5,
    )
    data = prepare(sessions, cfg, log=lambda _: None)
    run = tmp_path_factory.mktemp("atlas_run")
    result = train(cfg, data, run, progress=False)
    return run, data, result, cfg


def test_training_writes_a_complete_artifact(trained):
    run, _, result, _ = trained
    for name in (
        "config.json",
        "model.safetensors",
        "scene_autoencoder.safetensors",
        "normaliser.json",
        "residuals.json",
        "metrics.csv",
        "metrics.json",
        "loss.png",
        "checkpoint.pt",
    ):
        assert (run / name).exists(), name
    assert len(result["history"]) == 3
    assert result["history"][-1]["train_loss"] < result["history"][0]["train_loss"]
    assert np.isfinite(result["test"]["ade"]) and result["test"]["fde"] >= 0
    assert json.loads((run / "metrics.json").read_text())["best_epoch"] == result["best_epoch"]


def test_save_load_round_trip_gives_identical_outputs(trained):
    from xrdt.prediction.atlas.evaluate import predict
    from xrdt.prediction.atlas.run import load_run

    run, data, _, _ = trained
    r = load_run(run)
    a = predict(r.model, data.test, r.normaliser)
    b = predict(load_run(run).model, data.test, r.normaliser)
    np.testing.assert_array_equal(a, b)
    ref = ATLAS(r.config.model)
    from safetensors.torch import load_file

    ref.load_state_dict(load_file(str(run / "model.safetensors")))
    np.testing.assert_array_equal(predict(ref, data.test, r.normaliser), a)


def test_sigma_h_is_positive_definite_and_grows(trained):
    from xrdt.prediction.atlas.run import load_run

    sigma = load_run(trained[0]).sigma_h
    assert sigma.shape == (40, 2, 2)
    assert (np.linalg.eigvalsh(sigma) > 0).all()
    tr = np.trace(sigma, axis1=1, axis2=2)
    assert tr[-1] > tr[19] > tr[4] > tr[0]


def test_resume_continues_after_the_last_epoch(trained, tmp_path):
    import shutil

    from xrdt.prediction.atlas.train import train

    run, data, _, cfg = trained
    copy = tmp_path / "run"
    shutil.copytree(run, copy)
    more = cfg.model_copy(update={"epochs": 4})
    result = train(more, data, copy, resume=True, progress=False)
    assert [h["epoch"] for h in result["history"]] == [0, 1, 2, 3]


def test_load_run_names_what_is_missing(tmp_path):
    from xrdt.prediction.atlas.run import load_run

    with pytest.raises(FileNotFoundError, match=r"config\.json"):
        load_run(tmp_path)


def test_incomplete_or_damaged_runs_are_clear_errors(trained, tmp_path):
    """A run without its scene autoencoder used to load and predict 2.5x worse; a truncated
    model.safetensors gave a raw SafetensorError."""
    import shutil

    from xrdt.prediction.atlas.run import load_run

    run = trained[0]
    assert (run / "manifest.json").exists()
    a = tmp_path / "no_ae"
    shutil.copytree(run, a)
    (a / "scene_autoencoder.safetensors").unlink()
    with pytest.raises(FileNotFoundError, match=r"scene_autoencoder\.safetensors is missing"):
        load_run(a)
    b = tmp_path / "cut"
    shutil.copytree(run, b)
    data = (b / "model.safetensors").read_bytes()
    (b / "model.safetensors").write_bytes(data[: len(data) // 2])
    with pytest.raises(ValueError, match=r"model\.safetensors is damaged"):
        load_run(b)
    (b / "manifest.json").unlink()  # an old run without a manifest: the weights still fail cleanly
    with (
        pytest.warns(UserWarning, match="no manifest"),
        pytest.raises(ValueError, match="safetensors"),
    ):
        load_run(b)
    c = tmp_path / "flip"
    shutil.copytree(run, c)
    raw = bytearray((c / "normaliser.json").read_bytes())
    raw[len(raw) // 2] ^= 0x01
    (c / "normaliser.json").write_bytes(bytes(raw))
    with pytest.raises(ValueError, match=r"normaliser\.json is damaged: its SHA-256"):
        load_run(c)


def test_train_refuses_to_clobber_a_run(trained, tmp_path):
    import shutil

    from xrdt.prediction.atlas.train import train

    run, data, _, cfg = trained
    copy = tmp_path / "run"
    shutil.copytree(run, copy)
    before = {p.name: p.read_bytes() for p in copy.iterdir() if p.is_file()}
    with pytest.raises(ValueError, match="already holds a run"):
        train(cfg, data, copy, progress=False)
    other = cfg.model_copy(update={"lr": cfg.lr * 2})
    with pytest.raises(ValueError, match=r"config differs .*lr: "):
        train(other, data, copy, resume=True, progress=False)
    after = {p.name: p.read_bytes() for p in copy.iterdir() if p.is_file()}
    assert after == before  # nothing changed on either failure
    fresh = tmp_path / "fresh"
    with pytest.raises(FileNotFoundError, match="no checkpoint"):
        train(cfg, data, fresh, resume=True, progress=False)


def test_eval_run_uses_the_data_it_was_trained_on(trained, sessions, tmp_path):
    from typer.testing import CliRunner

    from xrdt.cli import app

    run = trained[0]
    r = CliRunner().invoke(app, ["eval", "--run", str(run)])
    assert r.exit_code == 0, r.output
    assert "test" in r.output
    eth = tmp_path / "eth_tree"
    (eth / "eth" / "test").mkdir(parents=True)
    r = CliRunner().invoke(app, ["eval", "--run", str(run), "--data", str(eth)])
    assert r.exit_code == 2 and "trained on sessions data" in " ".join(r.output.split())


# ------------------------------------------------------------------ the planner's predictor
def test_predictor_reproduces_the_model_on_a_recorded_window(trained, sessions):
    """Feeding a session's frames one by one gives the prediction of the training pipeline."""
    from xrdt.data.recording import read_session
    from xrdt.data.splits import read_manifest
    from xrdt.data.sync import synchronise
    from xrdt.data.windows import make_windows
    from xrdt.prediction.atlas.data import SessionData, scene_codes, session_tensors
    from xrdt.prediction.atlas.evaluate import predict
    from xrdt.prediction.atlas.predictor import ATLASPredictor, EgoObservation
    from xrdt.prediction.atlas.run import load_run

    run = load_run(trained[0])
    sid = read_manifest(sessions / "splits.json")["test"][0]
    s = read_session(sessions / f"{sid}.mcap")
    ss = synchronise(s)
    w = make_windows(ss, 20, 40, 10, 8)
    frames = np.stack([f.data for f in s.frames[ss.frame_topic]])
    data = SessionData(sid, w, frames)
    wt = session_tensors(data, run.normaliser, scene_codes(run.autoencoder, frames), 32)
    ref = predict(run.model, wt, run.normaliser)  # (W, 40, 3) in the last pose's frame
    kp_msgs = s.messages[ss.keypoint_topic]
    pred = ATLASPredictor(run)
    pred8 = ATLASPredictor(run, int8=True)
    j = len(w) // 2
    a = int(w.start[j]) - 1
    for g in range(a, a + 21):
        kp = np.zeros((0, 17, 2))
        if ss.keypoint_index[g] >= 0:
            people = kp_msgs[ss.keypoint_index[g]].people[:8]
            kp = np.array([p.keypoints for p in people]).reshape(-1, 17, 2)
        fi = ss.frame_index[g]
        ego = EgoObservation(
            pose=ss.pose[g, [0, 1, 3]],
            gaze=ss.gaze[g] if ss.gaze_valid[g] else None,
            keypoints=kp,
            segmentation=frames[fi] if fi >= 0 else None,
        )
        pred.observe(float(ss.t[g]), {}, ego={7: ego})
        pred8.observe(float(ss.t[g]), {}, ego={7: ego})
    out = pred.predict(40, 0.1)
    x, y, th = ss.pose[a + 20, [0, 1, 3]]
    c, sn = np.cos(th), np.sin(th)
    world = np.stack(
        [x + c * ref[j, :, 0] - sn * ref[j, :, 1], y + sn * ref[j, :, 0] + c * ref[j, :, 1]], -1
    )
    np.testing.assert_allclose(np.asarray(out.mean)[0], world, atol=1e-4)
    R = np.array([[c, -sn], [sn, c]])
    np.testing.assert_allclose(np.asarray(out.cov)[0], R @ run.sigma_h @ R.T, atol=1e-9)
    # int8 inference: the same prediction to within a few centimetres
    dev = np.linalg.norm(np.asarray(pred8.predict(40, 0.1).mean)[0] - world, axis=-1)
    assert dev.max() < 0.05, dev.max()
    with pytest.raises(ValueError, match="CPU only"):
        ATLASPredictor(run, device="cuda", int8=True)


def test_predictor_from_positions_only_and_its_errors(trained):
    from xrdt.prediction.atlas.predictor import ATLASPredictor

    pred = ATLASPredictor.load(trained[0])
    for k in range(3):  # warm-up: constant velocity
        pred.observe(0.1 * k, {1: np.array([0.0, 0.12 * k])})
    p = pred.predict(40, 0.1)
    np.testing.assert_allclose(np.asarray(p.mean)[0, -1], [0.0, 0.24 + 0.12 * 40], atol=1e-9)
    for k in range(3, 30):
        pred.observe(0.1 * k, {1: np.array([0.0, 0.12 * k])})
    p = pred.predict(20, 0.1)
    assert np.asarray(p.mean).shape == (1, 20, 2) and np.isfinite(np.asarray(p.mean)).all()
    assert (np.linalg.eigvalsh(np.asarray(p.cov)) > 0).all()
    with pytest.raises(ValueError, match="dt"):
        pred.predict(40, 0.2)
    with pytest.raises(ValueError, match="horizon"):
        pred.predict(41, 0.1)
    with pytest.raises(ValueError, match="finite"):
        pred.observe(3.0, {1: np.array([np.nan, 0.0])})
    with pytest.raises(ValueError, match="older"):
        pred.observe(0.5, {1: np.array([0.0, 0.0])})
    from xrdt.prediction.atlas.predictor import EgoObservation

    with pytest.raises(ValueError, match=r"\(M, 17, 2\)"):
        pred.observe(3.0, {}, ego={1: EgoObservation(np.zeros(3), keypoints=np.zeros((2, 5, 2)))})
    with pytest.raises(ValueError, match=r"finite \(3,\)"):
        pred.observe(3.0, {}, ego={1: EgoObservation(np.array([0.0, np.inf, 0.0]))})
    pred.observe(10.0, {2: np.array([1.0, 1.0])})  # track 1 is dropped after max_age
    assert pred.track_ids() == [2]


def test_closed_loop_episode_with_atlas_and_simulated_headsets(trained):
    from xrdt.planning import HAMPPI, MPPIConfig
    from xrdt.prediction.atlas.predictor import ATLASPredictor
    from xrdt.sim.egocentric import EgocentricRig
    from xrdt.sim.episode import run_episode
    from xrdt.sim.pedestrians import SocialForceCrowd
    from xrdt.sim.scenario import load_scenario

    spec = load_scenario("corridor")
    trial = spec.sample(0, 2)
    crowd = SocialForceCrowd(trial.walkers, trial.world)
    rig = EgocentricRig(trial.world, seed=0)
    predictor = ATLASPredictor.load(trained[0])
    seen = []

    def sensors(c):
        frames = rig.observe(c)
        seen.append(frames)
        return frames

    planner = HAMPPI(MPPIConfig(num_samples=64), world=trial.world, seed=0)
    res = run_episode(
        planner,
        trial.start,
        trial.goal,
        crowd,
        world=trial.world,
        predictor=predictor,
        max_time=1.0,
        sensors=sensors,
    )
    assert len(res.times) > 1
    assert len(seen) == 20 + len(res.times) - 1  # 2 s pre-roll at 10 Hz, then every step
    f = seen[-1][0]
    assert f.segmentation.shape == (48, 64) and f.pose.shape == (3,)
    assert predictor.track_ids() == [0, 1]


def test_cli_train_eval_and_errors(sessions, tmp_path):
    from typer.testing import CliRunner

    from xrdt.cli import app

    cfg = tmp_path / "tiny.yaml"
    cfg.write_text(
        "epochs: 1\nbatch_size: 32\nautoencoder: {epochs: 1, frames_per_session: 20}\n"
        "model: {d_model: 16, heads: 2, dropout: 0.0, use_scene: false}\n"
    )
    run = tmp_path / "run"
    runner = CliRunner()
    res = runner.invoke(
        app, ["train", "--data", str(sessions), "--config", str(cfg), "--out", str(run)]
    )
    assert res.exit_code == 0, res.output
    assert (run / "model.safetensors").exists() and "ADE" in res.output
    res = runner.invoke(
        app, ["eval", "--run", str(run), "--data", str(sessions), "--out", str(run)]
    )
    assert res.exit_code == 0, res.output
    assert "@4.0s" in res.output
    fp32 = json.loads((run / "eval.json").read_text())
    res = runner.invoke(
        app, ["eval", "--run", str(run), "--data", str(sessions), "--int8", "--out", str(run)]
    )
    assert res.exit_code == 0 and "(int8)" in res.output, res.output
    int8 = json.loads((run / "eval.json").read_text())
    assert int8["ade"] != fp32["ade"] and abs(int8["ade"] - fp32["ade"]) < 0.05 * fp32["ade"]
    res = runner.invoke(app, ["eval", "--run", str(tmp_path), "--data", str(sessions)])
    assert res.exit_code == 2 and "missing" in res.output
    bad = tmp_path / "bad.yaml"
    bad.write_text("epochs: 1\nlearning_rate: 3\n")
    res = runner.invoke(app, ["train", "--data", str(sessions), "--config", str(bad)])
    assert res.exit_code == 2 and "learning_rate" in res.output
    res = runner.invoke(app, ["train", "--data", str(tmp_path), "--out", str(tmp_path / "r")])
    assert res.exit_code == 2 and "splits.json" in res.output


def test_untrained_model_stands_still():
    m = ATLAS(tiny()).eval()  # residual_output="position"
    m.set_normalisation(torch.tensor([1.0, 0.0, 0.0]), torch.ones(3), torch.zeros(3), torch.ones(3))
    out = m.generate(batch())
    torch.testing.assert_close(out, m.start.expand_as(out))  # the origin, normalised


def test_untrained_velocity_residual_extrapolates_the_last_displacement():
    m = ATLAS(tiny(residual_output="velocity")).eval()
    tm, ts = torch.tensor([1.0, 0.0, 0.1]), torch.tensor([2.0, 1.0, 0.5])
    em, es = torch.tensor([0.1, 0.0, 0.0]), torch.tensor([0.05, 0.02, 0.01])
    m.set_normalisation(tm, ts, em, es)
    b = batch()
    last = b["H"][:, -1] * es + em  # raw (Δx, Δy, Δθ)
    out = m.generate(b) * ts + tm  # raw predictions
    k = torch.arange(1, 13, dtype=torch.float32)[None, :, None]
    torch.testing.assert_close(out, last[:, None] * k, atol=1e-4, rtol=1e-4)
    p = m(b, (last[:, None] * k - tm) / ts) * ts + tm  # teacher forcing on that path agrees
    torch.testing.assert_close(p, out, atol=1e-4, rtol=1e-4)


def test_bench_with_atlas_needs_a_run(tmp_path):
    from xrdt.experiments.benchrun import run_benchmark

    with pytest.raises(ValueError, match="atlas-run"):
        run_benchmark(
            scenario="corridor",
            peds=[1],
            trials=1,
            methods=["ha-mppi"],
            out=tmp_path,
            predictor="atlas",
        )
    with pytest.raises(FileNotFoundError, match="missing"):
        run_benchmark(
            scenario="corridor",
            peds=[1],
            trials=1,
            methods=["ha-mppi"],
            out=tmp_path,
            predictor="atlas",
            atlas_run=tmp_path,
        )
    with pytest.raises(ValueError, match="unknown predictor"):
        run_benchmark(
            scenario="corridor",
            peds=[1],
            trials=1,
            methods=["ha-mppi"],
            out=tmp_path,
            predictor="lstm",
        )


def test_cli_ablation_writes_the_table_and_figure(sessions, tmp_path):
    from typer.testing import CliRunner

    from xrdt.cli import app

    cfg = tmp_path / "abl.yaml"
    cfg.write_text(
        "epochs: 1\nbatch_size: 32\nautoencoder: {epochs: 1, frames_per_session: 20}\n"
        "model: {heads: 2, dropout: 0.0}\n"
    )
    out = tmp_path / "abl"
    res = CliRunner().invoke(
        app,
        [
            "ablation",
            *("--data", str(sessions), "--out", str(out), "--config", str(cfg)),
            *("--d-model", "16"),
        ],
    )
    assert res.exit_code == 0, res.output
    payload = json.loads((out / "ablation.json").read_text())
    assert list(payload["rows"]) == ["CV", "CV-3", "KF", *ABLATIONS]
    assert (out / "turning_example.png").exists() and "| ATLAS (TGXA) |" in (
        out / "ablation.md"
    ).read_text()
    # the baselines are the classical ones on the same windows
    cv = payload["rows"]["CV"]
    assert 0 < cv["ade"] < cv["fde"]


ETHUCY = Path(__file__).resolve().parents[2] / "shared" / "data" / "ethucy"


@pytest.mark.skipif(not ETHUCY.is_dir(), reason="shared ETH/UCY data not available")
def test_cli_ethucy_trains_the_h_p_variant(tmp_path):
    from typer.testing import CliRunner

    from xrdt.cli import app

    cfg = tmp_path / "eth.yaml"
    cfg.write_text(
        "data: ethucy\nepochs: 1\nbatch_size: 64\nmax_train_windows: 300\nmax_eval_windows: 100\n"
        "model: {d_model: 16, heads: 2, obs: 8, pred: 12, dt: 0.4, use_social: true, "
        "use_scene: false, use_gaze: false, person_features: 4}\n"
    )
    out = tmp_path / "eth"
    res = CliRunner().invoke(
        app,
        [
            "ethucy",
            *("--data", str(ETHUCY), "--config", str(cfg), "--out", str(out)),
            *("--scenes", "hotel"),
        ],
    )
    assert res.exit_code == 0, res.output
    row = json.loads((out / "ethucy.json").read_text())["scenes"]["hotel"]
    assert row["cv"]["ade"] == pytest.approx(0.32, abs=0.01)  # the shared reference
    assert np.isfinite(row["atlas_hp"]["ade"])
    bad = tmp_path / "bad.yaml"
    bad.write_text("data: ethucy\nmodel: {use_gaze: true}\n")
    res = CliRunner().invoke(
        app, ["ethucy", "--data", str(ETHUCY), "--config", str(bad), "--out", str(out)]
    )
    assert res.exit_code == 2 and "no video or gaze" in res.output
