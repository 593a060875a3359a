"""When the hub ticks: just after its headsets' frames (twin/phase.py)."""

import numpy as np
import pytest

from xrdt.twin.phase import shift_to, stream_phase, tick_phase

P = 0.1


def _arrivals(phase: float, n: int = 20, jitter: float = 0.002, seed: int = 0) -> list[float]:
    rng = np.random.default_rng(seed)
    return list(1000.0 + np.arange(n) * P + phase + rng.normal(0, jitter, n))


def test_a_stream_phase_is_its_late_arrivals_and_survives_the_wrap():
    assert stream_phase(_arrivals(0.040), P) == pytest.approx(0.040, abs=0.005)
    near_wrap = stream_phase(_arrivals(0.0995, jitter=0.001), P)
    assert near_wrap is not None
    assert min(near_wrap, P - near_wrap) < 0.003  # just before or just after 0
    assert stream_phase([1.0, 1.1], P) is None


def test_tick_follows_the_cluster_of_streams():
    streams = [_arrivals(0.030, seed=i) for i in range(8)]
    t = tick_phase(streams, P, margin=0.015)
    assert t == pytest.approx(0.045, abs=0.005)
    # every newest frame is at most the cluster's spread + margin old at such a tick
    ages = [(t - stream_phase(s, P)) % P for s in streams]
    assert max(ages) < 0.025


def test_two_clusters_tick_after_the_one_before_the_larger_gap():
    streams = [_arrivals(0.010), _arrivals(0.012, seed=1), _arrivals(0.040, seed=2)]
    t = tick_phase(streams, P, margin=0.01)
    assert t == pytest.approx(0.050, abs=0.005)  # after 0.04: the gap 0.04 -> 0.11 is largest


def test_spread_streams_leave_the_grid_alone():
    streams = [_arrivals(p, seed=i) for i, p in enumerate(np.linspace(0, P, 10, endpoint=False))]
    assert tick_phase(streams, P, margin=0.015) is None
    assert tick_phase([], P, margin=0.015) is None


def test_shift_is_the_short_way_round_and_zero_when_close():
    assert shift_to(5.02, 0.05, P, 0.005) == pytest.approx(0.03)
    assert shift_to(5.08, 0.01, P, 0.005) == pytest.approx(0.03)
    assert shift_to(5.05, 0.02, P, 0.005) == pytest.approx(-0.03)
    assert shift_to(5.052, 0.05, P, 0.005) == 0.0


def test_alignment_settings_are_validated(tmp_path):
    from xrdt.twin.config import HubConfig, load_hub_config

    assert HubConfig().align_ticks and HubConfig().align_margin == 0.015
    f = tmp_path / "hub.yaml"
    f.write_text("align_margin: -0.01\n")
    with pytest.raises(ValueError, match="align_margin"):
        load_hub_config(f)
    f.write_text("align_ticks: sometimes\n")
    with pytest.raises(ValueError, match="align_ticks"):
        load_hub_config(f)
