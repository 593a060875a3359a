"""`xrdt whatif --record FILE --at T`: the what-if service offline, on the twin a hub recording
held T seconds after its first tick.

The recording's inputs up to that time rebuild the twin's state as the hub had it (the robot, the
goal, the sensed obstacles, the strategy), and the predictions the hub published at its last tick
before T give the people's distributions; the what-if then runs as the hub would have run it.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from xrdt.twin import messages as m
from xrdt.twin import protocol as proto
from xrdt.twin.config import HubConfig
from xrdt.twin.record import read_recording
from xrdt.twin.state import state_for
from xrdt.twin.whatif import TwinView


def view_from_recording(path: str | Path, at: float) -> tuple[TwinView, HubConfig]:
    """The twin `at` s after the recording's first tick, and the hub's configuration.
    ValueError naming the problem (not a recording, T outside it, nothing to simulate)."""
    from xrdt.sim.scenario import load_scenario
    from xrdt.twin.decision import twin_view
    from xrdt.twin.environment import world_with

    rec = read_recording(path)
    cfg = rec.config
    ticks = [
        r.data["t"] for r in rec.records if r.direction == "event" and r.data["kind"] == "tick"
    ]
    if not ticks:
        raise ValueError(f"{path} holds no ticks")
    t_at = ticks[0] + at
    if not ticks[0] <= t_at <= ticks[-1]:
        raise ValueError(
            f"--at {at:g} s is outside the recording's {ticks[-1] - ticks[0]:.1f} s of ticks"
        )
    state = state_for(cfg)
    preds: dict | None = None
    for r in rec.records:
        if r.t > t_at:
            break
        if r.direction == "in" and proto.topic_type(r.topic) is not None:
            state.ingest(r.topic, r.client, proto.validate_msg(r.type_name, r.data, r.topic), r.t)
        elif r.direction == "event" and r.data["kind"] == "strategy":
            state.strategy = r.data["name"]
        elif r.direction == "event" and r.data["kind"] == "estop":
            state.set_estop(bool(r.data["value"]))
        elif r.direction == "out" and r.topic == "/xrdt/predictions":
            preds = r.data
    snap = state.snapshot(t_at, commit=False)
    out = None
    if preds is not None:
        arr = m.PredictionArray.model_validate(preds)
        if arr.predictions:
            mean = np.array([p.means for p in arr.predictions], dtype=np.float64)
            cov = np.array([p.covariances for p in arr.predictions], dtype=np.float64)
            cov = cov.reshape(*mean.shape[:2], 2, 2)
            out = _Predicted([p.id for p in arr.predictions], mean, cov)
    world = world_with(load_scenario(cfg.scenario).sample(cfg.seed, cfg.peds).world, snap.obstacles)
    return twin_view(snap, out, world, cfg.mppi_config().dt), cfg


class _Predicted:
    """What `twin_view` reads of a tick's output: the tracks and their distributions."""

    def __init__(self, ids: list[int], mean: np.ndarray, cov: np.ndarray) -> None:
        self.track_ids, self.mean, self.cov = ids, mean, cov
