"""Samples that follow the shortest free path to the goal (MPPI's guide samples).

MPPI explores with i.i.d. noise about its nominal sequence plus a few fixed families (arcs,
turn-then-go, stop-and-hold; see `MPPIPlanner`). None of them bends round a corner: starting at
rest, the only way round a table's near side that the samples held was a constant arc, and arcs
that clear the corner curve on into the wall behind it. In the room the robot then took the far
side of the table, the one an arc clears (paths up to 1.24× the shortest; ours). A guide sample
drives along the descent of the geodesic field (`geometry.GeodesicField.direction_at`) with a
heading controller, the way Nav2's MPPI seeds its critics with a global path; it is one sample
among the rest, and the costs decide whether it is taken.
"""

from __future__ import annotations

import numpy as np

from xrdt.geometry import GeodesicField
from xrdt.robot import UnicycleLimits


def follow_field(
    limits: UnicycleLimits,
    state: np.ndarray,
    previous: np.ndarray,
    field: GeodesicField,
    speeds: np.ndarray,
    steps: int,
    dt: float,
    turn_time: float = 0.5,
    delays: np.ndarray | None = None,
) -> np.ndarray:
    """Controls (G, steps, 2) that drive from `state` (3,) along the field's descent at the
    speeds (G,) m/s, within the limits from the control `previous` (2,) applied last, each
    after holding still (braking) for its delay (G,) steps (None: none).

    Heading control: ω = Δψ / `turn_time` (s) towards the descent, capped at ω_max; the speed is
    scaled by max(0, cos Δψ), so the robot turns on the spot when it faces away from its way.
    The rollout is the robot's exact zero-order-hold step (`robot.Unicycle.step`), written
    again in NumPy on purpose: a loop over the horizon for a handful of samples costs about
    1 ms per planner step on the host and about 6 ms as small torch operations (measured in the
    room, K = 1024, one thread)."""
    g = speeds.shape[0]
    x = np.repeat(np.asarray(state, dtype=np.float64)[None, :3], g, axis=0)
    prev = np.repeat(np.asarray(previous, dtype=np.float64)[None, :2], g, axis=0)
    rate = np.array(
        [
            np.inf if limits.accel_max is None else limits.accel_max * dt,
            np.inf if limits.alpha_max is None else limits.alpha_max * dt,
        ]
    )
    out = np.empty((g, steps, 2))
    for t in range(steps):
        d = field.direction_at(x[:, :2])
        err = np.angle(np.exp(1j * (np.arctan2(d[:, 1], d[:, 0]) - x[:, 2])))
        u = np.stack(
            (
                speeds * np.maximum(np.cos(err), 0.0),
                np.clip(err / turn_time, -limits.omega_max, limits.omega_max),
            ),
            axis=-1,
        )
        if delays is not None:
            u[t < delays] = 0.0
        u = np.clip(u, prev - rate, prev + rate)
        out[:, t] = u
        half = u[:, 1] * (0.5 * dt)
        chord = u[:, 0] * dt * np.sinc(half / np.pi)
        mid = x[:, 2] + half
        x = np.stack(
            (x[:, 0] + chord * np.cos(mid), x[:, 1] + chord * np.sin(mid), x[:, 2] + 2 * half),
            axis=-1,
        )
        prev = u
    return out
