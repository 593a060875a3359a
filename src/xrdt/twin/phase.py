"""When in its period the hub ticks: just after its headsets' frames arrive.

A 10 Hz tick samples 10 Hz headset streams; the age of the frame a tick uses is the streams'
phase against the tick grid, anywhere from ~0 to a whole period. Ticking just after the frames
arrive (as a control loop is locked to its sensor's frames) takes that phase out where the
streams arrive close together in the period; where they are spread round it (headsets that
started at random times), no phase serves all of them better and the grid is left alone.
Ours: the paper does not say when the hub samples.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np


def stream_phase(arrivals: Sequence[float], period: float, quantile: float = 0.9) -> float | None:
    """The phase (s, in [0, period)) by which a stream's frames have arrived in each period:
    the `quantile` of its arrival times' phases, taken around their circular mean (so that
    jitter across the wrap at 0 stays together). None for fewer than 3 arrivals."""
    if len(arrivals) < 3:
        return None
    ang = 2 * math.pi * (np.asarray(arrivals, dtype=np.float64) % period) / period
    centre = math.atan2(float(np.sin(ang).mean()), float(np.cos(ang).mean()))
    offset = (ang - centre + math.pi) % (2 * math.pi) - math.pi  # in [-π, π) about the centre
    late = centre + float(np.quantile(offset, quantile))
    return (late % (2 * math.pi)) * period / (2 * math.pi)


def tick_phase(streams: Sequence[Sequence[float]], period: float, margin: float) -> float | None:
    """The phase (s, in [0, period)) to tick at for these streams' arrival times (hub clock,
    s): `margin` after the last stream of the cluster before the largest gap between the
    streams' phases, so that every stream's newest frame is at most (period − gap + margin)
    old at a tick. None when no stream has enough arrivals or the largest gap is under
    2·margin (the streams are spread round the period)."""
    phases = sorted(p for p in (stream_phase(s, period) for s in streams) if p is not None)
    if not phases:
        return None
    nxt = [*phases[1:], phases[0] + period]
    gaps = [b - a for a, b in zip(phases, nxt, strict=True)]
    k = int(np.argmax(gaps))
    if gaps[k] < 2 * margin:
        return None
    return (phases[k] + margin) % period


def shift_to(next_wall: float, target: float, period: float, tolerance: float) -> float:
    """The shift (s, in [−period/2, period/2)) that moves a tick due at wall time `next_wall` to
    phase `target`; 0 within `tolerance`."""
    d = (target - next_wall % period) % period
    if d >= period / 2:
        d -= period
    return 0.0 if abs(d) <= tolerance else d
