"""The pretrained ATLAS run shipped in the package, and how one is installed there."""

import json
import shutil

import numpy as np
import pytest

from xrdt.prediction.atlas import pretrained
from xrdt.prediction.atlas.predictor import ATLASPredictor
from xrdt.prediction.atlas.run import CLOSED_LOOP_FILE, MANIFEST, load_run


def test_the_shipped_model_is_small_has_its_card_facts_and_drives():
    run = pretrained.pretrained_run()
    size = sum(p.stat().st_size for p in run.iterdir() if p.is_file())
    assert size <= 5 * 2**20, f"{size / 2**20:.1f} MB"
    r = load_run(run)  # checked against its manifest
    assert r.config.model.d_model == 64
    assert r.config.model.use_scene and r.config.model.use_gaze and r.config.model.use_social
    assert r.autoencoder is not None and r.autoencoder.classes == 7  # it knows the robot
    assert r.sigma_closed_loop is not None
    recipe = pretrained.recipe()
    assert {"data", "train", "sigma", "commit"} <= set(recipe) and "seed 2000" in recipe["data"]
    manifest = json.loads((run / MANIFEST).read_text())
    assert "folder" not in manifest["data"]  # no trainer's path in the package
    p = ATLASPredictor.load(run)
    np.testing.assert_allclose(p.sigma_h, r.sigma_closed_loop)


def test_install_copies_a_run_with_its_closed_loop_sigma(trained, tmp_path, monkeypatch):
    run = tmp_path / "run"
    shutil.copytree(trained[0], run)
    with pytest.raises(FileNotFoundError, match="xrdt sigma"):
        pretrained.install(run, {}, tmp_path / "dest")
    sigma = load_run(run).sigma_h * 1.5
    (run / CLOSED_LOOP_FILE).write_text(json.dumps({"sigma_h": sigma.tolist()}))
    dest = pretrained.install(run, {"data": "test"}, tmp_path / "dest")
    r = load_run(dest)
    np.testing.assert_allclose(r.sigma_closed_loop, sigma)
    assert json.loads((dest / "recipe.json").read_text()) == {"data": "test"}
    assert "folder" not in json.loads((dest / MANIFEST).read_text())["data"]
    monkeypatch.setattr(pretrained, "PRETRAINED", tmp_path / "nothing")
    with pytest.raises(FileNotFoundError, match="make atlas-model"):
        pretrained.pretrained_run()
