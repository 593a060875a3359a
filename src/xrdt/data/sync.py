"""Synchronise a session's streams onto a regular grid (10 Hz by default).

* Poses: positions interpolated linearly, angles on the circle (unwrapped, interpolated, wrapped).
* Gaze, frames and keypoints: the sample nearest to each grid time, if within `tolerance`.
* Gaps: a grid time with no sample on either side within `max_gap` s is marked invalid (NaN and
  a False mask); nothing is invented across a dropout.
* Clocks: each stream's sender stamps can be shifted by an offset (s) onto the receiver's clock;
  `estimate_clock_offset` gives the median of receive − send (sender clock + offset ≈ receiver).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from xrdt.data.recording import Session


def wrap(a: np.ndarray) -> np.ndarray:
    """Wrap angles to (-pi, pi]."""
    return np.pi - np.mod(np.pi - a, 2 * np.pi)


def estimate_clock_offset(send: np.ndarray, receive: np.ndarray) -> float:
    """Median of receive − send, s: the sender's clock plus this ≈ the receiver's clock
    (transport latency included; the median is robust to delayed packets)."""
    send, receive = np.asarray(send, float), np.asarray(receive, float)
    if send.size == 0:
        raise ValueError("cannot estimate a clock offset from an empty stream")
    return float(np.median(receive - send))


def grid(start: float, end: float, hz: float = 10.0) -> np.ndarray:
    """Times start, start + 1/hz, ... ≤ end."""
    if hz <= 0:
        raise ValueError(f"hz must be positive, got {hz}")
    n = int(np.floor((end - start) * hz + 1e-9)) + 1
    return start + np.arange(max(n, 0)) / hz


def _bracket_valid(
    times: np.ndarray, g: np.ndarray, max_gap: float
) -> tuple[np.ndarray, np.ndarray]:
    """Index of the sample at or before each grid time, and whether the grid time is a sample
    time or lies between two samples at most max_gap apart."""
    n = len(times)
    i = np.searchsorted(times, g, side="right") - 1
    i_c = np.clip(i, 0, max(n - 2, 0))
    on_sample = np.abs(times[np.clip(i, 0, n - 1)] - g) < 1e-9
    if n < 2:
        return i_c, on_sample
    inside = (i >= 0) & (i < n - 1)
    gap = times[i_c + 1] - times[i_c]
    return i_c, (inside & (gap <= max_gap)) | on_sample


def interpolate_pose(
    times: np.ndarray, pos: np.ndarray, ang: np.ndarray, g: np.ndarray, max_gap: float = 0.25
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Positions (T, 3) linearly and angles (T, 3) on the circle at grid times g (G,).
    Returns pos (G, 3), ang (G, 3), valid (G,); invalid rows are NaN."""
    order = np.argsort(times)
    t, p = np.asarray(times, float)[order], np.asarray(pos, float)[order]
    a = np.unwrap(np.asarray(ang, float)[order], axis=0)
    G = len(g)
    out_p = np.full((G, p.shape[1]), np.nan)
    out_a = np.full((G, a.shape[1]), np.nan)
    if len(t) == 0:
        return out_p, out_a, np.zeros(G, bool)
    _, valid = _bracket_valid(t, g, max_gap)
    for d in range(p.shape[1]):
        out_p[valid, d] = np.interp(g[valid], t, p[:, d])
    for d in range(a.shape[1]):
        out_a[valid, d] = wrap(np.interp(g[valid], t, a[:, d]))
    return out_p, out_a, valid


def nearest(times: np.ndarray, g: np.ndarray, tolerance: float = 0.05) -> np.ndarray:
    """(G,) index of the sample nearest each grid time, −1 where none is within tolerance."""
    t = np.asarray(times, float)
    if len(t) == 0:
        return np.full(len(g), -1)
    order = np.argsort(t)
    ts = t[order]
    j = np.clip(np.searchsorted(ts, g), 1, len(ts) - 1) if len(ts) > 1 else np.zeros(len(g), int)
    if len(ts) > 1:
        left, right = ts[j - 1], ts[j]
        j = np.where(np.abs(g - left) <= np.abs(right - g), j - 1, j)
    idx = order[j]
    return np.where(np.abs(t[idx] - g) <= tolerance, idx, -1)


@dataclass
class SyncedSession:
    """A session on a regular grid. t (G,); pose (G, 6) x, y, z, yaw, pitch, roll with pose_valid
    (G,); gaze (G, 2) with gaze_valid; frame_index (G,) into session.frames[frame_topic] and
    keypoint_index (G,) into session.messages[keypoint_topic] (−1: none within tolerance); robot
    (G, 3) x, y, yaw of the robot's odometry nearest each grid time, with robot_valid (G,) (False
    where the session has no robot or none within tolerance)."""

    t: np.ndarray
    pose: np.ndarray
    pose_valid: np.ndarray
    gaze: np.ndarray
    gaze_valid: np.ndarray
    frame_index: np.ndarray
    keypoint_index: np.ndarray
    session: Session
    frame_topic: str
    keypoint_topic: str
    robot: np.ndarray | None = None
    robot_valid: np.ndarray | None = None


def synchronise(
    session: Session,
    *,
    hz: float = 10.0,
    tolerance: float = 0.05,
    max_gap: float = 0.25,
    pose_topic: str = "/headset/pose",
    gaze_topic: str = "/headset/gaze",
    frame_topic: str = "/headset/segmentation",
    keypoint_topic: str = "/headset/keypoints",
    robot_topic: str = "/robot/odometry",
    clock_offsets: dict[str, float] | None = None,
) -> SyncedSession:
    """Resample a session's headset streams onto a grid spanning its poses (sender clock of the
    pose stream, shifted by `clock_offsets[topic]` per topic when given)."""
    off = clock_offsets or {}
    poses = session.messages.get(pose_topic, [])
    if not poses:
        raise ValueError(f"session has no {pose_topic} messages to synchronise on")
    tp = np.array([m.stamp for m in poses]) + off.get(pose_topic, 0.0)
    g = grid(float(tp.min()), float(tp.max()), hz)
    pos = np.array([[m.x, m.y, m.z] for m in poses])
    ang = np.array([[m.yaw, m.pitch, m.roll] for m in poses])
    p, a, pv = interpolate_pose(tp, pos, ang, g, max_gap)
    gz = session.messages.get(gaze_topic, [])
    gaze = np.full((len(g), 2), np.nan)
    gaze_valid = np.zeros(len(g), bool)
    if gz:
        tg = np.array([m.stamp for m in gz]) + off.get(gaze_topic, 0.0)
        k = nearest(tg, g, tolerance)
        hit = k >= 0
        uv = np.array([[m.u, m.v] for m in gz])
        ok = np.array([m.valid for m in gz])
        gaze[hit] = uv[k[hit]]
        gaze_valid[hit] = ok[k[hit]]
        gaze[~gaze_valid] = np.nan
    frames = session.frames.get(frame_topic, [])
    fi = nearest(np.array([f.stamp for f in frames]) + off.get(frame_topic, 0.0), g, tolerance)
    kp = session.messages.get(keypoint_topic, [])
    ki = nearest(np.array([m.stamp for m in kp]) + off.get(keypoint_topic, 0.0), g, tolerance)
    odo = session.messages.get(robot_topic, [])
    robot = np.zeros((len(g), 3))
    ri = nearest(np.array([m.stamp for m in odo]) + off.get(robot_topic, 0.0), g, tolerance)
    robot_valid = ri >= 0
    if odo:
        odo_poses = np.array([[m.x, m.y, m.yaw] for m in odo])
        robot[robot_valid] = odo_poses[ri[robot_valid]]
    return SyncedSession(
        g,
        np.concatenate([p, a], 1),
        pv,
        gaze,
        gaze_valid,
        fi,
        ki,
        session,
        frame_topic,
        keypoint_topic,
        robot,
        robot_valid,
    )
