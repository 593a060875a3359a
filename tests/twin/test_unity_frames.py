"""Unity (left-handed, y up) to the twin's map frame (right-handed, z up), as docs/headset.md
gives it: axes, rotations (checked as matrices acting on vectors), inverses, and the two-point
calibration."""

from __future__ import annotations

import math

import numpy as np
import pytest

from xrdt.twin.messages import Quaternion
from xrdt.twin.unity import (
    Calibration,
    M,
    quaternion_matrix,
    ros_to_unity_quaternion,
    ros_to_unity_vector,
    unity_to_ros_quaternion,
    unity_to_ros_vector,
)


def _rz(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def test_axes():
    assert unity_to_ros_vector([0, 0, 1]).tolist() == [1, 0, 0]  # Unity forward: map x
    assert unity_to_ros_vector([0, 1, 0]).tolist() == [0, 0, 1]  # Unity up: map z
    assert unity_to_ros_vector([1, 0, 0]).tolist() == [0, -1, 0]  # Unity right: map -y
    assert np.linalg.det(M) == pytest.approx(-1.0)  # a change of handedness


def test_rotations_act_the_same_on_vectors_in_both_frames():
    rng = np.random.default_rng(1)
    for _ in range(500):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        v = rng.normal(size=3)
        in_unity = unity_to_ros_vector(quaternion_matrix(q) @ v)
        in_map = quaternion_matrix(unity_to_ros_quaternion(q)) @ unity_to_ros_vector(v)
        assert np.allclose(in_unity, in_map)
        assert np.allclose(ros_to_unity_vector(unity_to_ros_vector(v)), v)
        assert np.allclose(ros_to_unity_quaternion(unity_to_ros_quaternion(q)), q)


def test_a_head_turned_right_in_unity_has_yaw_minus_90_degrees():
    # Quaternion.Euler(0, 90, 0): Unity turns clockwise seen from above (left-handed), to the
    # right; in map that is yaw -π/2.
    s = math.sin(math.pi / 4)
    q = unity_to_ros_quaternion([0.0, s, 0.0, s])
    assert Quaternion(x=q[0], y=q[1], z=q[2], w=q[3]).yaw() == pytest.approx(-math.pi / 2)
    # Looking down 30° (Euler(30, 0, 0)): pitch +30° about map y (nose down, REP 103).
    s, c = math.sin(math.pi / 12), math.cos(math.pi / 12)
    q = unity_to_ros_quaternion([s, 0.0, 0.0, c])
    fwd = quaternion_matrix(q) @ [1.0, 0.0, 0.0]
    assert fwd[2] == pytest.approx(-0.5) and fwd[1] == pytest.approx(0.0, abs=1e-12)


def test_two_point_calibration_recovers_the_transform():
    rng = np.random.default_rng(2)
    for _ in range(100):
        yaw, t = rng.uniform(-math.pi, math.pi), rng.uniform(-10, 10, 2)
        true = Calibration(yaw, float(t[0]), float(t[1]))
        map_pts = rng.uniform(-5, 5, (2, 2))
        if np.linalg.norm(map_pts[1] - map_pts[0]) < 0.6:
            continue
        # The same floor points in Unity's world (y = 0 is the floor).
        local = (_rz(-yaw)[:2, :2] @ (map_pts - t).T).T
        unity = [ros_to_unity_vector([p[0], p[1], 0.0]) for p in local]
        cal = Calibration.from_two_points(unity, map_pts)
        assert cal.yaw == pytest.approx(true.yaw) and cal.x == pytest.approx(true.x)
        assert np.allclose(cal.position(unity[1])[:2], map_pts[1])
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        want = _rz(yaw) @ quaternion_matrix(unity_to_ros_quaternion(q))
        assert np.allclose(quaternion_matrix(cal.orientation(q)), want)
        g = rng.normal(size=3)
        assert np.allclose(cal.direction(g), _rz(yaw) @ unity_to_ros_vector(g))
    with pytest.raises(ValueError, match="not the same points"):
        Calibration.from_two_points([[0, 0, 0], [0, 0, 1]], [[0, 0], [3, 0]])
