"""The geometry of ATLAS's features, in one place for training, evaluation, the planner's
predictor and ETH/UCY (so what a model sees when it is served is what it saw in training).

Everything is expressed in the *heading frame* of the last observed pose: x forward along its
yaw, y to its left. Arrays are NumPy; yaw broadcasts against the points' leading dimensions.
"""

from __future__ import annotations

import numpy as np

from xrdt.data.sync import wrap

__all__ = [
    "ego_motion",
    "from_heading_frame",
    "rotate_covariances",
    "targets",
    "to_heading_frame",
    "to_world",
    "walking_yaws",
    "wrap",
]


def to_heading_frame(v: np.ndarray, yaw: np.ndarray | float) -> np.ndarray:
    """World vectors v (..., 2) into the frame of heading `yaw` (rad, broadcast to v[..., 0])."""
    c, s = np.cos(yaw), np.sin(yaw)
    return np.stack([c * v[..., 0] + s * v[..., 1], -s * v[..., 0] + c * v[..., 1]], -1)


def from_heading_frame(v: np.ndarray, yaw: np.ndarray | float) -> np.ndarray:
    """Vectors v (..., 2) in the frame of heading `yaw` back into the world frame."""
    c, s = np.cos(yaw), np.sin(yaw)
    return np.stack([c * v[..., 0] - s * v[..., 1], s * v[..., 0] + c * v[..., 1]], -1)


def rotate_covariances(cov: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """Σ (T, 2, 2) in the heading frame → world, per yaw (n,): (n, T, 2, 2) = R Σ Rᵀ."""
    c, s = np.cos(yaw), np.sin(yaw)
    R = np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)  # (n, 2, 2)
    return np.einsum("nij,tjk,nlk->ntil", R, cov, R)


def walking_yaws(mean: np.ndarray, current: np.ndarray, fallback: np.ndarray) -> np.ndarray:
    """Yaw (n,) of each predicted walk, rad: the direction from `current` (n, 2) to the last
    predicted position mean[:, -1] (mean: (n, T, 2)); `fallback` (n,) where the prediction
    moves less than 1 mm (a person standing still has no walking direction)."""
    d = np.asarray(mean)[:, -1, :2] - np.asarray(current)[:, :2]
    moving = np.hypot(d[:, 0], d[:, 1]) > 1e-3
    return np.where(moving, np.arctan2(d[:, 1], d[:, 0]), np.asarray(fallback, dtype=np.float64))


def ego_motion(xy: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """H (..., T, 3) from T + 1 poses xy (..., T+1, 2), yaw (..., T+1): the displacements
    between consecutive poses in the heading frame of the last one, and the yaw changes."""
    d = np.diff(xy, axis=-2)
    last = yaw[..., -1:]
    return np.concatenate([to_heading_frame(d, last), wrap(np.diff(yaw, axis=-1))[..., None]], -1)


def targets(
    xy: np.ndarray, yaw: np.ndarray, xy_last: np.ndarray, yaw_last: np.ndarray | float
) -> np.ndarray:
    """Targets (..., T, 3) of future poses xy (..., T, 2), yaw (..., T): position relative to
    the last observed pose in its heading frame, and yaw relative to its yaw."""
    yl = np.asarray(yaw_last, dtype=np.float64)
    rel = to_heading_frame(xy - xy_last[..., None, :], yl[..., None])
    return np.concatenate([rel, wrap(yaw - yl[..., None])[..., None]], -1)


def robot_features(
    robot: np.ndarray, xy_last: np.ndarray, yaw_last: np.ndarray | float
) -> np.ndarray:
    """ATLAS's robot stream R (..., T, 4) from robot poses (..., T, 3) x, y, yaw (world): the
    robot's position relative to the wearer's last observed pose in its heading frame (m) and its
    heading relative to that pose's as (cos, sin)."""
    rel = targets(robot[..., :2], robot[..., 2], xy_last, yaw_last)
    return np.concatenate([rel[..., :2], np.cos(rel[..., 2:]), np.sin(rel[..., 2:])], -1)


def to_world(rel: np.ndarray, xy_last: np.ndarray, yaw_last: np.ndarray | float) -> np.ndarray:
    """Predicted positions rel (..., T, ≥2) in the last pose's heading frame → world (..., T, 2)."""
    yl = np.asarray(yaw_last, dtype=np.float64)
    return from_heading_frame(rel[..., :2], yl[..., None]) + xy_last[..., None, :]
