"""The on-disk cache of measured arrays (Σ_h): a stored entry is returned instead of measured
again, keyed on its arguments; damaged entries are measured again; parallel processes measure
an entry once; a cache that cannot be written or is turned off still gives the value."""

import multiprocessing as mp
import time

import numpy as np
import pytest

from xrdt import diskcache
from xrdt.diskcache import cached_array, entry_key


@pytest.fixture
def folder(tmp_path, monkeypatch):
    monkeypatch.setenv("XRDT_CACHE_DIR", str(tmp_path / "cache"))
    return tmp_path / "cache"


def _counting(value):
    calls = []

    def compute():
        calls.append(1)
        return np.asarray(value, dtype=float)

    return compute, calls


def test_a_stored_entry_is_returned_and_other_arguments_are_measured(folder):
    compute, calls = _counting([1.0, 2.0])
    a = cached_array("t", {"x": 1}, compute)
    b = cached_array("t", {"x": 1}, compute)
    assert np.array_equal(a, b) and len(calls) == 1
    cached_array("t", {"x": 2}, compute)
    cached_array("u", {"x": 1}, compute)
    assert len(calls) == 3
    assert len(list(folder.glob("*.npy"))) == 3


def test_a_damaged_or_rejected_entry_is_measured_again(folder):
    compute, calls = _counting([3.0])
    cached_array("t", {"x": 1}, compute)
    (folder / f"{entry_key('t', {'x': 1})}.npy").write_bytes(b"\x93NUMPY garbage")
    assert np.array_equal(cached_array("t", {"x": 1}, compute), [3.0]) and len(calls) == 2
    # A stored array the caller rejects (here: wrong shape) is replaced by a new measurement.
    pair = cached_array("t", {"x": 1}, compute, valid=lambda a: a.shape == (2,))
    assert np.array_equal(pair, [3.0])
    assert len(calls) == 3


def test_the_key_follows_the_package_source(folder, monkeypatch):
    key = entry_key("t", {"x": 1})
    monkeypatch.setattr(diskcache, "source_hash", lambda: "another source")
    assert entry_key("t", {"x": 1}) != key


def test_off_or_unwritable_still_gives_the_value(tmp_path, monkeypatch):
    compute, calls = _counting([4.0])
    monkeypatch.setenv("XRDT_CACHE_DIR", "off")
    assert np.array_equal(cached_array("t", {}, compute), [4.0])
    assert np.array_equal(cached_array("t", {}, compute), [4.0]) and len(calls) == 2
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    monkeypatch.setenv("XRDT_CACHE_DIR", str(blocker / "cache"))
    assert np.array_equal(cached_array("t", {}, compute), [4.0]) and len(calls) == 3


def _slow_entry(folder: str, log: str) -> float:
    import os

    os.environ["XRDT_CACHE_DIR"] = folder

    def compute():
        with open(log, "a") as f:
            f.write("measured\n")
        time.sleep(0.5)
        return np.array([7.0])

    return float(cached_array("slow", {}, compute)[0])


def test_parallel_processes_measure_an_entry_once(tmp_path):
    log = tmp_path / "log"
    with mp.get_context("spawn").Pool(2) as pool:
        out = pool.starmap(_slow_entry, [(str(tmp_path / "cache"), str(log))] * 2)
    assert out == [7.0, 7.0]
    assert log.read_text().count("measured") == 1


def test_kalman_sigma_h_is_the_same_stored_or_measured(folder, tmp_path):
    from xrdt.prediction.kalman import KalmanPredictor
    from xrdt.prediction.residuals import measure_residual_covariance
    from xrdt.sim.walks import kalman_residual_covariance, simulated_walks

    kalman_residual_covariance.cache_clear()
    stored = kalman_residual_covariance("room", 20, 0.1, 3, 5)
    assert len(list(folder.glob("kalman-sigma-h-*.npy"))) == 1
    kalman_residual_covariance.cache_clear()
    assert np.array_equal(kalman_residual_covariance("room", 20, 0.1, 3, 5), stored)
    fresh, _ = measure_residual_covariance(simulated_walks("room", 3, 5), KalmanPredictor, 20, 0.1)
    assert np.array_equal(stored, fresh)
    # A scenario file with other content is another entry, whatever its name.
    from xrdt.sim.scenario import load_scenario

    spec = load_scenario("room").model_dump(mode="json")
    spec["max_time"] = 20.0
    path = tmp_path / "room.yaml"
    import yaml

    path.write_text(yaml.safe_dump(spec))
    kalman_residual_covariance(str(path), 20, 0.1, 3, 5)
    assert len(list(folder.glob("kalman-sigma-h-*.npy"))) == 2
    kalman_residual_covariance.cache_clear()
