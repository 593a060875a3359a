"""Unity's frame to the twin's, for headset apps (docs/headset.md).

Unity's world is left-handed, y up, z forward, x right; the twin's `map` is right-handed, z up,
x forward, y left (ROS REP 103). The axes map as map = (z, -x, y) of Unity (the matrix `M`,
det -1: a reflection, which is what changes the handedness). A rotation keeps its angle and its
axis maps as a pseudovector (-M a), so a Unity quaternion (x, y, z, w) is (-z, x, -y, w) in map
axes: the conversions ROS# (`Unity2Ros`) uses.

Unity's world origin and heading are wherever the app started; `Calibration` is the rigid
transform from the converted Unity world to `map` (a yaw about z and a translation), found from
two floor points marked in both frames.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

#: map axes of Unity's: map_vector = M @ unity_vector
M = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])


def unity_to_ros_vector(v: Sequence[float]) -> np.ndarray:
    """(3,) Unity position or direction → the same in right-handed z-up axes."""
    x, y, z = (float(a) for a in v)
    return np.array([z, -x, y])


def ros_to_unity_vector(v: Sequence[float]) -> np.ndarray:
    x, y, z = (float(a) for a in v)
    return np.array([-y, z, x])


def unity_to_ros_quaternion(q: Sequence[float]) -> np.ndarray:
    """Unity quaternion (x, y, z, w) → (x, y, z, w) of the same rotation in z-up axes."""
    x, y, z, w = (float(a) for a in q)
    return np.array([-z, x, -y, w])


def ros_to_unity_quaternion(q: Sequence[float]) -> np.ndarray:
    x, y, z, w = (float(a) for a in q)
    return np.array([y, -z, -x, w])


def quaternion_matrix(q: Sequence[float]) -> np.ndarray:
    """(3, 3) rotation of a unit quaternion (x, y, z, w), as both Unity and ROS apply it."""
    x, y, z, w = np.asarray(q, float) / np.linalg.norm(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])  # fmt: skip


@dataclass(frozen=True)
class Calibration:
    """map ← Unity world (after the axis change): a yaw about z (rad) and a translation (m)."""

    yaw: float = 0.0
    x: float = 0.0
    y: float = 0.0
    z: float = 0.0

    @staticmethod
    def from_two_points(
        unity: Sequence[Sequence[float]], map_xy: Sequence[Sequence[float]]
    ) -> Calibration:
        """From two floor points, each marked in Unity (x, y, z) and known in map (x, y)."""
        a = np.array([unity_to_ros_vector(p)[:2] for p in unity])
        b = np.asarray(map_xy, float)
        if a.shape != (2, 2) or b.shape != (2, 2):
            raise ValueError("calibration needs exactly two points in each frame")
        da, db = a[1] - a[0], b[1] - b[0]
        if np.linalg.norm(da) < 0.5 or np.linalg.norm(db) < 0.5:
            raise ValueError("calibration points must be at least 0.5 m apart")
        scale = np.linalg.norm(db) / np.linalg.norm(da)
        if abs(scale - 1.0) > 0.05:
            raise ValueError(
                f"the two points are {np.linalg.norm(da):.2f} m apart in Unity and "
                f"{np.linalg.norm(db):.2f} m in map: not the same points"
            )
        yaw = math.atan2(db[1], db[0]) - math.atan2(da[1], da[0])
        c, s = math.cos(yaw), math.sin(yaw)
        t = b[0] - np.array([[c, -s], [s, c]]) @ a[0]
        return Calibration(math.atan2(s, c), float(t[0]), float(t[1]))

    def position(self, unity: Sequence[float]) -> np.ndarray:
        """A Unity world position → map (m)."""
        p = unity_to_ros_vector(unity)
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        return np.array([c * p[0] - s * p[1] + self.x, s * p[0] + c * p[1] + self.y, p[2] + self.z])

    def direction(self, unity: Sequence[float]) -> np.ndarray:
        """A Unity direction (e.g. gaze) → map (rotation only)."""
        p = unity_to_ros_vector(unity)
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        return np.array([c * p[0] - s * p[1], s * p[0] + c * p[1], p[2]])

    def orientation(self, unity: Sequence[float]) -> np.ndarray:
        """A Unity rotation (x, y, z, w) → map (x, y, z, w)."""
        qx, qy, qz, qw = unity_to_ros_quaternion(unity)
        h = self.yaw / 2
        cz, sz = math.cos(h), math.sin(h)  # q_yaw = (0, 0, sz, cz), composed on the left
        return np.array([
            cz * qx - sz * qy,
            cz * qy + sz * qx,
            cz * qz + sz * qw,
            cz * qw - sz * qz,
        ])  # fmt: skip
