"""The anytime tick: the next tick plans with as many samples as fit the budget, so a slow tick
degrades the plan rather than missing the deadline; replay plans with the recorded samples."""

from __future__ import annotations

import numpy as np
import pytest

from xrdt.experiments.encounters import oncoming_encounter
from xrdt.planning import HAMPPI, MPPIConfig
from xrdt.twin.anytime import SampleBudget


def test_a_slow_tick_shrinks_the_next_and_fast_ones_grow_it_back_gradually():
    b = SampleBudget(1024, 256, budget_ms=60.0)
    assert b.samples == 1024
    # one slow tick (a new goal's field, say) changes nothing; a second in a row does
    assert b.observe(1024, 90.0) == 1024
    assert b.observe(1024, 40.0) == 1024
    assert b.observe(1024, 0.2 * 1024) == 1024
    # 0.2 ms per sample (a loaded machine): 1024 samples took 205 ms, 60 ms fit 300 → 288
    assert b.observe(1024, 0.2 * 1024) == 288
    assert 0.2 * b.samples <= 60.0
    # much slower still: never below `least`
    assert b.observe(288, 10.0 * 288) == 256
    assert b.observe(256, 10.0 * 256) == 256
    # quiet again (0.02 ms per sample): back up by at most 1.5x per tick, then to `most`
    seen = [b.observe(b.samples, 0.02 * b.samples) for _ in range(20)]
    assert seen[0] <= 1.5 * 256 and seen == sorted(seen) and seen[-1] == 1024
    assert all(k % 32 == 0 for k in seen)


def test_the_budget_refuses_what_cannot_be_met():
    with pytest.raises(ValueError, match="least <= most"):
        SampleBudget(100, 200, 10.0)
    with pytest.raises(ValueError, match="budget_ms must be > 0"):
        SampleBudget(100, 10, 0.0)
    b = SampleBudget(100, 10, 10.0)
    assert b.observe(0, 5.0) == 100 and b.observe(50, float("nan")) == 100


def test_the_planner_plans_with_the_samples_it_is_given():
    enc = oncoming_encounter(2)

    def run(samples):
        p = HAMPPI(MPPIConfig(num_samples=256, horizon=20), world=enc.world, seed=4)
        plans = [p.step(enc.state, enc.goal, enc.prediction, samples=samples) for _ in range(2)]
        return p, plans

    p, full = run(None)
    _, same = run(256)
    np.testing.assert_array_equal(full[-1].control.numpy(), same[-1].control.numpy())
    _, few = run(p.structured_rows + 16)
    assert few[-1].info["samples"] == p.structured_rows + 16 == few[-1].info["num_samples"]
    assert full[-1].info["samples"] == 256
    for bad in (p.structured_rows, 257, 0, True, 100.5):
        with pytest.raises(ValueError, match=r"samples must be an integer in \["):
            p.step(enc.state, enc.goal, enc.prediction, samples=bad)
