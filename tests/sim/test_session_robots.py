"""Sessions with a robot among the walkers: it drives (HA-MPPI or the scripted policy), the
walkers see and avoid it, it is drawn in the segmentation and hides people but has no keypoints,
and its pose is the session's /robot/odometry."""

import json

import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from xrdt.cli import app
from xrdt.data.recording import read_session
from xrdt.data.segmentation import OBSTACLE, PERSON, ROBOT
from xrdt.geometry import World
from xrdt.prediction.atlas.model import SceneAutoencoder
from xrdt.robot import Unicycle
from xrdt.sim.sensing import Camera, HeadsetConfig, render, sense, wall_segments
from xrdt.sim.session_robots import ScriptedRobot
from xrdt.sim.synthetic import SessionRobotConfig, SynthConfig, _walk, generate_session


def _robot_cfg(policy: str, minutes: float = 0.4) -> SynthConfig:
    return SynthConfig(
        session_minutes=minutes,
        scenarios=["corridor"],
        robot=SessionRobotConfig(share=1.0, policies={policy: 1.0}),
    )


@pytest.mark.parametrize("policy", ["scripted", "ha-mppi"])
def test_a_session_with_a_robot_has_its_odometry_and_draws_it(tmp_path, policy):
    info = generate_session(tmp_path / "r.mcap", "r", _robot_cfg(policy), seed=3)
    s = read_session(tmp_path / "r.mcap")
    assert s.problems == []
    odo = s.messages["/robot/odometry"]
    assert len(odo) == info["frames"] == len(s.frames["/headset/segmentation"])
    xy = np.array([[o.x, o.y] for o in odo])
    path = np.linalg.norm(np.diff(xy, axis=0), axis=1)
    assert path.sum() > 2.0  # it drove
    assert max(o.v for o in odo) > 0.3
    seg = np.stack([f.data for f in s.frames["/headset/segmentation"]])
    assert (seg == ROBOT).any(axis=(1, 2)).sum() > 5  # in view in several frames
    # keypoints are people only: at most the other walkers of the corridor per frame
    n_others = 2
    assert max(len(m.people) for m in s.messages["/headset/keypoints"]) <= n_others


def test_walkers_keep_clear_of_the_robot_and_it_changes_their_walk():
    """The social force walkers avoid the robot: they never touch it, and the same walk without
    the robot (the same draws) goes differently."""
    cfg = _robot_cfg("scripted")
    for seed in (4, 5, 6):
        walk = _walk("corridor", cfg, np.random.default_rng(seed))
        assert walk.robot is not None and walk.policy == "scripted"
        dist = np.linalg.norm(walk.pos - walk.robot[:, None, :2], axis=-1)
        assert (dist - walk.radii - walk.robot_radius).min() > 0.0, seed
    alone = _walk("corridor", SynthConfig(scenarios=["corridor"]), np.random.default_rng(6))
    assert alone.robot is None
    n = min(len(alone.pos), len(walk.pos))
    assert not np.allclose(alone.pos[:n], walk.pos[:n])


def test_the_scripted_robot_yields_to_a_person_close_ahead():
    world = World.corridor()
    robot = ScriptedRobot(
        world, np.array([0.0, 0.0, 0.0]), np.array([10.0, 0.0]), np.random.default_rng(0)
    )
    robot._pause_until = -1.0  # no pause drawn for this test
    robot.pause_rate = 0.0

    class Crowd:
        def __init__(self, p):
            self.pos, self.vel, self.radii = np.array([p]), np.zeros((1, 2)), np.array([0.3])

    u, plan = robot.act(0.0, Crowd([robot.yield_distance * 0.5 + 0.8, 0.0]))
    assert u[0] == 0.0 and plan is not None and plan.shape == (31, 3)
    u, plan = robot.act(0.0, Crowd([-2.0, 0.0]))  # behind it: no reason to stop
    assert u[0] == pytest.approx(robot.cruise, rel=0.05)
    x = torch.as_tensor(robot.state)
    for _ in range(30):  # the broadcast plan is the command held for 3 s
        x = Unicycle.step(x, torch.as_tensor(u), 0.1)
    assert np.allclose(plan[-1], x.numpy(), atol=1e-9)
    assert robot.keep_right > 0 and u[1] < 0  # it heads for its lane, right of the centre line


def test_the_robot_is_drawn_and_hides_the_legs_of_a_person_behind_it():
    cfg = HeadsetConfig()
    cam = Camera.of(cfg)
    segs = wall_segments(World.corridor())
    eye = np.array([0.0, 0.0])
    person = np.array([[3.8, 0.0]])
    robot = np.array([2.5, 0.0, 0.5])
    seg, _, robot_d = render(cam, segs, eye, 0.0, person, np.array([0.3]), cfg.wall_height, robot)
    centre = cam.width // 2
    col = seg[:, centre]
    assert (col == ROBOT).any() and (col == PERSON).any()  # head and torso above the robot
    assert robot_d[:, centre] == pytest.approx([2.0, 3.0], abs=0.05)  # its front and back
    rng = np.random.default_rng(0)
    args = (cam, segs, eye, 0.0, np.array([3.0, 0.0]), person, np.array([[-0.1, 0.0]]))
    _, _, seen = sense(*args, np.array([0.3]), cfg, rng, robot=robot)
    _, _, free = sense(*args, np.array([0.3]), cfg, rng)
    hidden = np.array(seen[0].scores) == 0
    assert not (np.array(free[0].scores) == 0).any()
    assert hidden[-2:].all() and not hidden[:5].any()  # ankles hidden, the face seen


def test_an_autoencoder_from_before_the_robot_class_sees_a_robot_as_an_obstacle():
    seg = torch.zeros(1, 48, 64, dtype=torch.uint8)
    seg[0, 10:20, 10:20] = ROBOT
    old = SceneAutoencoder(classes=6).one_hot(seg)
    assert old.shape[1] == 6 and bool(old[0, OBSTACLE, 15, 15] == 1)
    new = SceneAutoencoder().one_hot(seg)
    assert new.shape[1] == 7 and bool(new[0, ROBOT, 15, 15] == 1)
    with pytest.raises(ValueError, match="robot"):
        SceneAutoencoder().one_hot(seg + 7)


def test_synth_with_a_robot_on_two_workers_writes_what_one_writes(tmp_path):
    runner = CliRunner()
    args = ["synth", "--hours", "0.01", "--session-minutes", "0.2", "--seed", "7",
            "--scenario", "corridor", "--robot-share", "1",
            "--robot-policy", "scripted"]  # fmt: skip
    for name, workers in (("one", "1"), ("two", "2")):
        r = runner.invoke(app, [*args, "--out", str(tmp_path / name), "--workers", workers])
        assert r.exit_code == 0, r.output
    info = json.loads((tmp_path / "two" / "synth.json").read_text())
    assert info["sessions"] == 3 and info["config"]["robot"]["share"] == 1.0
    for sid in ("synth_00007", "synth_00008", "synth_00009"):
        a, b = (read_session(tmp_path / d / f"{sid}.mcap") for d in ("one", "two"))
        assert a.messages["/robot/odometry"] == b.messages["/robot/odometry"]
        assert a.messages["/headset/gaze"] == b.messages["/headset/gaze"]


def test_synth_names_a_bad_robot_policy_or_weight(tmp_path):
    runner = CliRunner()
    r = runner.invoke(app, ["synth", "--out", str(tmp_path), "--robot-policy", "teleport"])
    assert r.exit_code != 0 and "teleport" in r.output
    r = runner.invoke(app, ["synth", "--out", str(tmp_path), "--robot-policy", "scripted=lots"])
    assert r.exit_code != 0 and "weight" in " ".join(r.output.split())
    r = runner.invoke(app, ["synth", "--out", str(tmp_path), "--scenario", "moon"])
    assert r.exit_code != 0 and "moon" in r.output
    assert not list(tmp_path.glob("*.mcap"))
