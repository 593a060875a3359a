import numpy as np
import pytest

from xrdt.data.recording import Frame, SessionWriter, read_session
from xrdt.data.schema import (
    EyeGaze,
    HeadsetPose,
    Keypoints2D,
    PersonKeypoints,
    RobotOdometry,
    SessionMetadata,
)
from xrdt.data.splits import read_manifest, split_sessions, write_manifest
from xrdt.data.sync import estimate_clock_offset, interpolate_pose, nearest, synchronise
from xrdt.data.windows import Normaliser, make_windows


def test_pose_interpolation_linear_and_on_the_circle():
    t = np.array([0.0, 0.2])
    pos = np.array([[0.0, 0, 0], [2.0, 4, 0]])
    ang = np.array([[3.0, 0, 0], [-3.0, 0, 0]])  # crossing ±pi: the short way round
    p, a, ok = interpolate_pose(t, pos, ang, np.array([0.1]))
    assert ok.all()
    np.testing.assert_allclose(p[0], [1.0, 2.0, 0.0])
    assert abs(abs(a[0, 0]) - np.pi) < 0.3


def test_gaps_are_marked_not_invented():
    t = np.array([0.0, 0.1, 0.2, 1.0, 1.1])
    pos = np.c_[t, t, t]
    _, _, ok = interpolate_pose(t, pos, np.zeros((5, 3)), np.arange(0, 1.11, 0.1), max_gap=0.25)
    assert ok.tolist() == [True, True, True] + [False] * 7 + [True, True]


def test_nearest_with_tolerance():
    idx = nearest(np.array([0.0, 0.11, 0.5]), np.array([0.0, 0.1, 0.2, 0.3, 0.49]), tolerance=0.05)
    assert idx.tolist() == [0, 1, -1, -1, 2]


def test_clock_offset():
    send = np.arange(100) * 0.1
    recv = send + 2.5 + np.random.default_rng(0).exponential(0.01, 100)
    assert estimate_clock_offset(send, recv) == pytest.approx(2.5, abs=0.02)


def _session(tmp_path, offset=0.0, robot=False):
    path = tmp_path / "s.mcap"
    with SessionWriter(path, SessionMetadata(session_id="a")) as w:
        if robot:  # 10 Hz odometry for the first 1.5 s: 2 m ahead, 1 m left, facing back
            for k in range(15):
                t = 0.1 * k
                w.write(
                    "/robot/odometry",
                    RobotOdometry(stamp=t, receive_stamp=t, x=t + 2.0, y=1.0, yaw=np.pi),
                )
        for k in range(100):  # 20 Hz poses walking +x at 1 m/s, turning slowly
            t = 0.05 * k
            w.write(
                "/headset/pose",
                HeadsetPose(
                    stamp=t,
                    receive_stamp=t + offset,
                    x=t,
                    y=0.0,
                    z=1.7,
                    yaw=0.1 * t,
                    pitch=0,
                    roll=0,
                ),
            )
            w.write(
                "/headset/gaze",
                EyeGaze(stamp=t + 0.01, receive_stamp=t, u=100 + k, v=50, valid=k % 10 != 0),
            )
        for k in range(0, 50, 2):
            t = 0.1 * k
            w.write_frame("/headset/segmentation", Frame(t, t, np.full((8, 8), k % 5, np.uint8)))
            w.write(
                "/headset/keypoints",
                Keypoints2D(
                    stamp=t,
                    receive_stamp=t,
                    people=[
                        PersonKeypoints(
                            track_id=1, keypoints=[(float(k), 1.0)] * 17, scores=[1.0] * 17
                        )
                    ],
                ),
            )
    return read_session(path)


def test_synchronise_and_windows(tmp_path):
    s = synchronise(_session(tmp_path))
    assert len(s.t) == 50 and s.pose_valid.all()
    np.testing.assert_allclose(s.pose[:, 0], s.t, atol=1e-9)
    assert (s.frame_index[::2] >= 0).all() and (s.frame_index[1::2] == -1).all()
    ws = make_windows(s, obs=10, pred=20, stride=5)
    assert len(ws) == 4  # starts 0, 5, 10, 15 need 31 frames of 50
    np.testing.assert_allclose(np.hypot(ws.H[0, :, 0], ws.H[0, :, 1]), 0.1, atol=1e-9)  # 1 m/s
    # (Δx, Δy) are in the last observed pose's frame: the walk is along x, the head turned by
    # 0.01 rad per frame, so the displacement points to −yaw_last.
    yaw_last = s.pose[ws.start[0] + 9, 3]
    np.testing.assert_allclose(
        ws.H[0, -1, :2], 0.1 * np.array([np.cos(yaw_last), -np.sin(yaw_last)]), atol=1e-9
    )
    np.testing.assert_allclose(ws.H[0, :, 2], 0.01, atol=1e-9)
    # Targets are in the last observed pose's frame: almost straight ahead.
    assert ws.target[0, -1, 0] == pytest.approx(2.0, abs=0.05) and abs(ws.target[0, -1, 1]) < 0.25
    assert ws.P_mask[0].sum() == 5 and ws.C.shape == (4, 10)
    assert not ws.G_mask[0].all()  # the tracker's invalid samples stay invalid
    norm = Normaliser.fit(ws)
    assert norm.apply("H", ws.H).shape == ws.H.shape
    assert not ws.R_mask.any() and "R" not in norm.mean  # no robot in this session


def test_windows_carry_the_robot_pose_relative_to_the_last_observed_pose(tmp_path):
    s = synchronise(_session(tmp_path, robot=True))
    assert s.robot_valid[:15].all() and not s.robot_valid[15:].any()
    ws = make_windows(s, obs=10, pred=20, stride=5)
    assert ws.R.shape == (4, 10, 4)
    # window 0 observes frames 1..10, all with odometry; at frame g the robot is at (t + 2, 1)
    # facing −x, and the wearer's last pose (frame 10) at (1, 0) with yaw 0.1
    last = ws.start[0] + 9
    yaw = s.pose[last, 3]
    for k, g in enumerate(range(ws.start[0], last + 1)):
        d = np.array([s.t[g] + 2.0 - s.pose[last, 0], 1.0])
        c, sn = np.cos(yaw), np.sin(yaw)
        np.testing.assert_allclose(ws.R[0, k, :2], [c * d[0] + sn * d[1], -sn * d[0] + c * d[1]])
        np.testing.assert_allclose(ws.R[0, k, 2:], [np.cos(np.pi - yaw), np.sin(np.pi - yaw)])
    assert ws.R_mask[0].all()
    assert ws.R_mask[1].sum() == 9  # frames 6..15: the robot's odometry stopped after frame 14
    assert not ws.R_mask[3].any() and not ws.R[3].any()  # frames 16..25: no robot, zeros
    norm = Normaliser.fit(ws)
    assert norm.mean["R"].shape == (4,)
    n = norm.normalise(ws)
    np.testing.assert_allclose(n.R[0], norm.apply("R", ws.R[0]))
    assert not n.R[3].any()  # absent frames stay zero after normalisation


def test_splits_are_disjoint_and_deterministic(tmp_path):
    ids = [f"s{i:02d}" for i in range(20)]
    a, b = split_sessions(ids, seed=3), split_sessions(ids, seed=3)
    assert a == b and a != split_sessions(ids, seed=4)
    assert set(a["train"]) | set(a["val"]) | set(a["test"]) == set(ids)
    assert not (set(a["train"]) & set(a["val"])) and not (set(a["val"]) & set(a["test"]))
    assert (len(a["train"]), len(a["val"]), len(a["test"])) == (14, 3, 3)
    m = write_manifest(tmp_path / "splits.json", a, 3)
    assert read_manifest(m) == a
    with pytest.raises(ValueError, match="unique"):
        split_sessions(["a", "a"])


def test_clock_offset_correction_aligns_streams(tmp_path):
    # The eye tracker's clock runs 0.5 s behind the headset's: corrected, gaze samples land on
    # the grid again.
    path = tmp_path / "o.mcap"
    with SessionWriter(path, SessionMetadata(session_id="o")) as w:
        for k in range(30):
            t = 0.1 * k
            w.write(
                "/headset/pose",
                HeadsetPose(stamp=t, receive_stamp=t, x=t, y=0, z=1.7, yaw=0, pitch=0, roll=0),
            )
            w.write("/headset/gaze", EyeGaze(stamp=t - 0.5, receive_stamp=t, u=float(k), v=0))
    s = read_session(path)
    plain = synchronise(s)
    fixed = synchronise(s, clock_offsets={"/headset/gaze": 0.5})
    assert plain.gaze_valid.sum() < fixed.gaze_valid.sum() == 30
    np.testing.assert_allclose(fixed.gaze[:, 0], np.arange(30))
    send = np.array([m.stamp for m in s.messages["/headset/gaze"]])
    recv = np.array([m.receive_stamp for m in s.messages["/headset/gaze"]])
    assert estimate_clock_offset(send, recv) == pytest.approx(0.5)
