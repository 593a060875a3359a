"""ATLAS runs: missing and damaged files, clobbering, eval --run."""

from __future__ import annotations

import pytest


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
    r = CliRunner().invoke(app, ["eval", "--run", str(run), "--split", "all"])
    assert r.exit_code == 0 and "the all split" in " ".join(r.output.split()), r.output
    r = CliRunner().invoke(app, ["eval", "--run", str(run), "--split", "holdout"])
    assert r.exit_code == 2 and "no split 'holdout'" in " ".join(r.output.split()), r.output
    eth = tmp_path / "eth_tree"
    (eth / "eth" / "test").mkdir(parents=True)
    r = CliRunner().invoke(app, ["eval", "--run", str(run), "--data", str(eth)])
    assert r.exit_code == 2 and "trained on sessions data" in " ".join(r.output.split())
