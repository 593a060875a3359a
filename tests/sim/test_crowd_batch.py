"""B worlds' crowds stepped at once (sim/crowd_batch.py) move every world's people as B separate
crowds do, with people of different worlds never meeting."""

import numpy as np
import pytest

from xrdt.sim.crowd_batch import CrowdBatch
from xrdt.sim.crowds import CROWDS
from xrdt.sim.scenario import load_scenario


def _worlds(B: int):
    spec = load_scenario("corridor")
    trials = [spec.sample(seed, peds=2, plan_aware=seed % 2 == 1) for seed in range(B)]
    return trials, trials[0].world


@pytest.mark.parametrize("model", ["social_force", "orca"])
def test_a_batch_of_crowds_moves_as_separate_crowds(model):
    B = 4
    trials, world = _worlds(B)
    batch = CrowdBatch([t.walkers for t in trials], world, model)
    single = [CROWDS.get(model)(t.walkers, world) for t in trials]
    # Each world's robot drives its own way; the plan is its straight line.
    robot = np.array([[0.0, 0.0], [1.0, 0.3], [2.0, -0.3], [3.0, 0.0]])
    vel = np.array([[1.0, 0.0], [0.8, 0.0], [0.0, 0.0], [0.5, 0.1]])
    dt = 0.1
    for _ in range(80):
        plan = robot[:, None] + vel[:, None] * (dt * np.arange(41))[None, :, None]
        batch.step(dt, robot, vel, 0.5, plan, dt)
        for b, c in enumerate(single):
            c.step(dt, robot[b], vel[b], 0.5, plan[b], dt)
        robot = robot + dt * vel
    want = np.stack([c.pos for c in single])
    np.testing.assert_allclose(batch.pos, want, rtol=0, atol=1e-9)
    assert batch.pos.shape == (B, 2, 2)
    # They moved, and the still robot of world 2 made its people avoid it.
    assert np.linalg.norm(batch.pos - np.stack([[w.start for w in t.walkers] for t in trials]),
                          axis=-1).min() > 1.0  # fmt: skip


def test_people_of_different_worlds_do_not_meet():
    """Two worlds with a person at the same place: batched, neither feels the other."""
    trials, world = _worlds(1)
    w = trials[0].walkers[:1]
    batch = CrowdBatch([w, w], world, "social_force")
    alone = CROWDS.get("social_force")(w, world)
    for _ in range(30):
        batch.step(0.1, np.full((2, 2), 50.0), np.zeros((2, 2)))
        alone.step(0.1, np.full(2, 50.0), np.zeros(2))
    np.testing.assert_allclose(batch.pos[0], alone.pos, atol=1e-12)
    np.testing.assert_allclose(batch.pos[1], alone.pos, atol=1e-12)


def test_worlds_with_different_head_counts_are_refused():
    trials, world = _worlds(2)
    with pytest.raises(ValueError, match="same people"):
        CrowdBatch([trials[0].walkers, trials[1].walkers[:1]], world, "social_force")
