"""The twin's lost people (twin/lost.py, twin/state.py): a region grown at walking speed through
free space, carved only by observations, cleared by an operator; the planner and the watchdog
keep the robot from it."""

from __future__ import annotations

import math

import numpy as np
import pytest

from xrdt.geometry import World
from xrdt.twin import messages as m
from xrdt.twin.config import HubConfig, WatchdogConfig
from xrdt.twin.lost import LostConfig, LostRegion, lost_prediction
from xrdt.twin.state import TwinState, state_for
from xrdt.twin.tick import TickEngine, predictions_msg
from xrdt.twin.watchdog import speed_limit

CORRIDOR = World.corridor(length=20.0, width=2.5, x0=-2.0)


def _tracked(t: float, people: dict[int, tuple[float, float]], coverage=None):
    return m.TrackedPersonArray.model_validate(
        {"header": {"stamp": m.Time.of(t).model_dump()},
         "people": [{"id": i, "position": {"x": x, "y": y}} for i, (x, y) in people.items()],
         "coverage": [{"x": x, "y": y} for x, y in (coverage or [])]}
    )  # fmt: skip


def _odom(t: float, x: float, y: float = 0.0):
    return m.Odometry.model_validate(
        {
            "header": {"stamp": m.Time.of(t).model_dump()},
            "pose": {"pose": {"position": {"x": x, "y": y}}},
        }
    )


def test_a_region_grows_at_walking_speed_and_not_through_walls():
    cfg = LostConfig(speed=1.5)
    r = LostRegion(CORRIDOR, np.array([8.0, 0.0]), since=0.0, t=0.5, cfg=cfg)
    v = r.view(np.array([0.0, 0.0]), 0.5)
    assert v.distance == pytest.approx(8.0 - 0.75, abs=0.15)
    r.grow(2.5)  # 2.5 s unseen: 3.75 m
    v = r.view(np.array([0.0, 0.0]), 2.5)
    assert 8.0 - 3.75 - 0.8 < v.distance < 8.0 - 3.75 + 0.15  # 8-connected: a little faster
    ys = r.ys[np.nonzero(r.cells)[1]]
    assert ys.max() < 1.25 + 0.1 and ys.min() > -1.25 - 0.1  # never inside or past the walls


def test_scan_beams_carve_a_region_and_an_empty_one_is_forgotten():
    st = TwinState(world=CORRIDOR)
    st.ingest("/robot/odom", "r", _odom(10.0, 5.0), receive=10.0)
    st.ingest("/people/tracked", "t", _tracked(10.0, {1: (7.0, 0.0)}), receive=10.0)
    st.snapshot(10.0)
    st.ingest("/robot/odom", "r", _odom(10.7, 5.0), receive=10.7)
    snap = st.snapshot(10.7)
    assert list(snap.lost) == [0]
    # A 360° scan with no return within 10 m: every reachable cell is seen empty.
    scan = m.LaserScan.model_validate(
        {"angle_min": -math.pi, "angle_max": math.pi, "angle_increment": math.radians(0.5),
         "range_min": 0.1, "range_max": 20.0, "ranges": [None] * 720}
    )  # fmt: skip
    st.ingest("/scan", "r", scan, receive=10.75)
    snap = st.snapshot(10.8)
    assert snap.lost == {} and snap.people == {}
    assert st.lost_log[-1][1:] == (0, "observed empty")


def test_a_scan_that_hits_the_person_keeps_them_lost():
    st = TwinState(world=CORRIDOR)
    st.ingest("/robot/odom", "r", _odom(10.0, 5.0), receive=10.0)
    st.ingest("/people/tracked", "t", _tracked(10.0, {1: (7.0, 0.0)}), receive=10.0)
    st.snapshot(10.0)
    st.snapshot(10.7)
    angles = -math.pi + math.radians(0.5) * np.arange(720)
    ranges = [2.0 - 0.3 if abs(a) < math.radians(9) else None for a in angles]  # a body ahead
    scan = m.LaserScan.model_validate(
        {"angle_min": -math.pi, "angle_max": math.pi, "angle_increment": math.radians(0.5),
         "range_min": 0.1, "range_max": 20.0, "ranges": ranges}
    )  # fmt: skip
    st.ingest("/scan", "r", scan, receive=10.75)
    assert list(st.snapshot(10.8).lost) == [0]  # the shadow behind what the beams hit


def test_a_tracker_coverage_and_a_headset_that_sees_nobody_carve_a_region():
    st = TwinState(world=CORRIDOR)
    st.ingest("/people/tracked", "t", _tracked(10.0, {1: (7.0, 0.0)}), receive=10.0)
    st.snapshot(10.0)
    st.snapshot(11.0)
    box = [(4.0, -2.0), (10.0, -2.0), (10.0, 2.0), (4.0, 2.0)]
    other = _tracked(11.1, {2: (9.0, 0.0)}, coverage=box)
    st.ingest("/people/tracked", "t", other, receive=11.1)
    cells = st.regions["tracked/1"].cells
    xs = st.regions["tracked/1"].xs[np.nonzero(cells)[0]]
    assert not ((xs > 4.1) & (xs < 8.3)).any()  # carved but round the person it reports
    assert ((xs > 8.4) & (xs < 9.6)).any() or xs.max() < 9.6
    # A headset that sees nobody vouches for its view; one that sees someone does not.
    cam = m.CameraInfo(height=480, width=640, k=[400.0, 0, 320, 0, 400.0, 240, 0, 0, 1])
    st.ingest("/headset/h/camera_info", "h", cam, receive=11.2)
    st.ingest("/headset/h/keypoints", "h", m.Keypoints2D(), receive=11.2)
    back = m.Quaternion.of_yaw(math.pi).model_dump()  # looking down the corridor at them
    pose = m.PoseStamped.model_validate(
        {"header": {"stamp": m.Time.of(11.2).model_dump()},
         "pose": {"position": {"x": 13.0, "y": 0.0}, "orientation": back}}
    )  # fmt: skip
    before = int(st.regions["tracked/1"].cells.sum())
    st.ingest("/headset/h/pose", "h", pose, receive=11.2)
    assert int(st.regions["tracked/1"].cells.sum()) < before


def test_clear_lost_names_what_is_not_lost_and_clears_what_is():
    st = TwinState(world=CORRIDOR)
    st.ingest("/people/tracked", "t", _tracked(10.0, {1: (7.0, 0.0), 2: (9.0, 0.0)}), receive=10.0)
    st.snapshot(10.0)
    st.snapshot(11.0)
    with pytest.raises(ValueError, match="not lost: 7"):
        st.clear_lost([7], 11.0, "op")
    assert sorted(st.snapshot(11.1, commit=False).lost) == [0, 1]
    assert st.clear_lost([1], 11.2, "op") == [1]
    assert st.clear_lost(None, 11.3, "op") == [0]
    assert st.snapshot(11.4).lost == {} and st.lost_log[-1] == (11.3, 0, "op")
    # Seen again after a clear: tracked again, under the id of that tracker's track.
    st.ingest("/people/tracked", "t", _tracked(12.0, {1: (7.0, 0.0)}), receive=12.0)
    assert list(st.snapshot(12.0).people) == [0]


def test_a_failed_ingest_leaves_nothing_behind():
    st = TwinState(world=CORRIDOR, per_source_cap=2)
    before = (dict(st.people), dict(st.clocks))
    with pytest.raises(ValueError, match="at most 2 people"):
        st.ingest("/people/tracked", "t", _tracked(1.0, {1: (1, 0), 2: (2, 0), 3: (3, 0)}), 1.0)
    assert (dict(st.people), dict(st.clocks)) == before
    st.snapshot(1.5)  # still readable


def _planned_with_a_lost_person(robot_x: float, person_x: float, t_lost: float):
    """A corridor twin and tick engine: the robot at robot_x, a tracked person at person_x seen
    at t = 10 s only, a goal at 15 m; the snapshot and tick at t_lost, with them lost."""
    cfg = HubConfig(
        scenario="corridor", peds=0, samples=256, tick_process=False, insecure_local=True
    )
    st = state_for(cfg)
    engine = TickEngine(cfg)
    st.ingest("/robot/odom", "r", _odom(10.0, robot_x), receive=10.0)
    st.ingest("/people/tracked", "t", _tracked(10.0, {1: (person_x, 0.0)}), receive=10.0)
    goal = m.PoseStamped.model_validate({"pose": {"position": {"x": 15.0}}})
    st.ingest("/xrdt/goal", "op", goal, receive=10.0)
    engine.step(st.snapshot(10.0))
    st.ingest("/robot/odom", "r", _odom(t_lost, robot_x), receive=t_lost)
    snap = st.snapshot(t_lost)
    return st, engine, snap, engine.step(snap)


def test_the_planner_sees_a_lost_person_and_the_watchdog_slows_the_robot():
    _, engine, snap, out = _planned_with_a_lost_person(5.0, 7.0, 12.0)
    assert out.lost_ids == [0] and 0 in out.track_ids
    assert predictions_msg(out, engine.dt)["predictions"] == []  # drawn as a region instead
    h = out.track_ids.index(0)
    assert np.linalg.norm(out.mean[h, -1] - snap.robot[:2]) < 0.6  # it walks at the robot
    cap, why = speed_limit(snap, WatchdogConfig(), 0.5)
    assert cap == pytest.approx(0.2) and "lost person 0" in why[0]
    mean, _ = lost_prediction(snap.lost[0], snap.robot[:2], 40, 0.1, 1.5, 0.1)
    assert mean.shape == (40, 2)


def test_the_foxglove_scene_draws_a_lost_persons_region():
    from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate

    from xrdt.twin.foxglove_view import SCENE, SceneBuilder

    st, _, snap, out = _planned_with_a_lost_person(2.0, 9.0, 11.5)
    view = SceneBuilder(st.world, 0.5).messages(out, snap, np.zeros(2), False)
    scene = SceneUpdate.FromString(next(v.data for v in view if v.topic == SCENE))
    lost = next(e for e in scene.entities if e.id == "lost")
    assert len(lost.lines) == 1 and len(lost.lines[0].points) >= 4
    xs = [p.x for p in lost.lines[0].points]
    assert min(xs) < 9.0 < max(xs)  # round where they were last seen
    assert lost.texts[0].text.startswith("lost 0")
