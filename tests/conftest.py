"""Shared fixtures: CUDA, and synthetic sessions with one tiny trained ATLAS run (trained once
per test run, for the ATLAS and experiment tests)."""

import os
from pathlib import Path

import pytest
import torch

# Under pytest-xdist (`make test` runs two workers on the two cores) each worker gets one thread.
torch.set_num_threads(1 if os.environ.get("PYTEST_XDIST_WORKER") else 2)
# Σ_h measured once per run and shared by both workers and their pools (xrdt.diskcache), in the
# project's ignored pytest cache rather than the user's.
os.environ.setdefault("XRDT_CACHE_DIR", str(Path(__file__).parents[1] / ".pytest_cache" / "xrdt"))


@pytest.fixture
def cuda_device() -> str:
    if not torch.cuda.is_available():
        pytest.skip("no CUDA GPU")
    return "cuda"


@pytest.fixture(scope="session")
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


@pytest.fixture(scope="session")
def trained(sessions, tmp_path_factory):
    from xrdt.prediction.atlas.config import AutoencoderConfig, TrainConfig
    from xrdt.prediction.atlas.data import prepare
    from xrdt.prediction.atlas.model import ablation_config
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


# Modules whose tests wait on wall-clock episodes of separate processes (tens of seconds each):
# run first, so that on two workers they overlap the rest instead of forming the suite's tail.
FIRST = ("tests/twin/test_live.py", "tests/twin/test_recording_replay.py")


def pytest_collection_modifyitems(config, items):
    items.sort(key=lambda item: not item.nodeid.startswith(FIRST))  # stable: modules stay whole
