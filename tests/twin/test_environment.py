"""Environment sync: an occupancy grid on /map, or laser scans on /scan, become obstacles in the
planner's world (about 0.45 s on an idle machine, printed), and the plan keeps clear of them."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from shapely.geometry import Point, Polygon
from twin_helpers import OdomFeeder, goal_msg, roslibpy, wait_for

from xrdt.twin import messages as m
from xrdt.twin.environment import Environment
from xrdt.twin.protocol import ProtocolError, validate_msg


def grid_msg(block: tuple[float, float, float, float], yaw: float = 0.0) -> dict:
    """A 0.1 m grid over x 0..12, y -1.5..1.5 (origin (0, -1.5)), occupied in `block`
    (x0, y0, x1, y1, in the grid's own frame)."""
    res, w, h = 0.1, 120, 30
    xs, ys = (np.arange(w) + 0.5) * res, (np.arange(h) + 0.5) * res - 1.5
    X, Y = np.meshgrid(xs, ys)
    x0, y0, x1, y1 = block
    data = np.where((X > x0) & (X < x1) & (Y > y0) & (Y < y1), 100, 0)
    data[0, :5] = -1  # some unknown cells
    q = {"x": 0, "y": 0, "z": math.sin(yaw / 2), "w": math.cos(yaw / 2)}
    return {
        "header": {"frame_id": "map"},
        "info": {"resolution": res, "width": w, "height": h,
                 "origin": {"position": {"x": 0.0, "y": -1.5, "z": 0.0}, "orientation": q}},
        "data": data.ravel().tolist(),
    }  # fmt: skip


def test_an_occupied_block_becomes_one_polygon_and_only_a_change_counts():
    env = Environment()
    assert env.grid(
        validate_msg("nav_msgs/msg/OccupancyGrid", grid_msg((4.5, -1.5, 5.5, -0.2)), "t")
    )
    (poly,) = env.polygons
    p = Polygon(poly)
    assert p.area == pytest.approx(1.0 * 1.3, rel=0.05)
    assert p.contains(Point(5.0, -0.8)) and not p.contains(Point(5.0, 0.0))
    v = env.version
    assert not env.grid(
        validate_msg("nav_msgs/msg/OccupancyGrid", grid_msg((4.5, -1.5, 5.5, -0.2)), "t")
    )
    assert env.version == v
    assert env.grid(validate_msg("nav_msgs/msg/OccupancyGrid", grid_msg((0, 0, 0, 0)), "t"))
    assert env.polygons == () and env.version == v + 1
    # A grid whose origin is turned by 90°: the block turns with it about the origin (0, -1.5),
    # from grid cells x 4.5..5.5, y 0..1.3 to map x -1.3..0, y 3..4.
    env.grid(
        validate_msg(
            "nav_msgs/msg/OccupancyGrid", grid_msg((4.5, -1.5, 5.5, -0.2), math.pi / 2), "t"
        )
    )
    assert Polygon(env.polygons[0]).contains(Point(-0.65, 3.5))


def test_scans_accumulate_into_obstacles():
    env = Environment(min_hits=3)
    n = 41
    scan = m.LaserScan(angle_min=-0.2, angle_max=0.2, angle_increment=0.01, range_min=0.1,
                       range_max=10.0, ranges=[3.0] * (n - 1) + [None])  # fmt: skip
    robot = np.array([1.0, 0.0, 0.0])
    assert not env.scan(scan, None)  # no odometry yet: dropped
    assert not env.scan(scan, robot) and not env.scan(scan, robot)
    assert env.scan(scan, robot)  # the third hit on each cell
    (poly,) = env.polygons
    xs = np.asarray(poly)[:, 0]
    assert 3.7 < xs.min() and xs.max() < 4.2  # the arc at 3 m ahead of x = 1


def test_a_malformed_grid_is_refused_naming_the_problem():
    bad = grid_msg((4.5, -1.5, 5.5, -0.2))
    bad["data"] = bad["data"][:-3]
    with pytest.raises(ProtocolError, match="data holds 3597 cells; a 120x30 grid holds 3600"):
        validate_msg("nav_msgs/msg/OccupancyGrid", bad, "publish /map")
    bad = grid_msg((4.5, -1.5, 5.5, -0.2))
    bad["data"][7] = 300
    with pytest.raises(ProtocolError, match=r"-1 \(unknown\) or 0\.\.100"):
        validate_msg("nav_msgs/msg/OccupancyGrid", bad, "publish /map")


def test_a_new_obstacle_on_map_reaches_the_planner_and_the_plan_keeps_off_it(hub):
    ros = roslibpy.Ros(host="127.0.0.1", port=hub.port)
    ros.run(timeout=20)
    feeder = OdomFeeder(ros, 2.0, 0.0).start()
    try:
        roslibpy.Topic(ros, "/xrdt/goal", "geometry_msgs/msg/PoseStamped").publish(
            roslibpy.Message(goal_msg(9.0, 0.0))
        )
        wait_for(lambda: len(hub.call(lambda: hub.hub._last_out.plan if hub.hub._last_out else [])),
                 10, "a plan")  # fmt: skip
        base = hub.call(lambda: len(hub.hub.engine.world.polygons))
        topic = roslibpy.Topic(ros, "/map", "nav_msgs/msg/OccupancyGrid")
        topic.advertise()
        t0 = time.monotonic()
        topic.publish(roslibpy.Message(grid_msg((4.5, -1.5, 5.5, -0.2))))
        wait_for(lambda: hub.call(lambda: len(hub.hub.engine.world.polygons)) == base + 1, 5,
                 "the obstacle in the planner's world")  # fmt: skip
        latency = time.monotonic() - t0
        rebuild = hub.call(lambda: hub.hub.engine.world_rebuild_ms)
        # The next plans keep the robot's footprint off the block.
        time.sleep(0.5)
        plan = hub.call(lambda: hub.hub._last_out.plan.copy())
        block = Polygon([(4.5, -1.5), (5.5, -1.5), (5.5, -0.2), (4.5, -0.2)])
        clearance = min(block.distance(Point(x, y)) for x, y, _ in plan)
        print(f"\n/map obstacle in the planner's world after {latency * 1e3:.0f} ms "
              f"(rebuild {rebuild:.0f} ms); plan clearance {clearance:.2f} m")  # fmt: skip
        # The latency is printed, not asserted: a timed assertion fails on a loaded machine
        # (1.23 s with two trainings beside the suite; rebuild 1.15 s), and timing targets
        # belong in benchmarks. What must hold is that it arrives (the wait above) and is used.
        radius = hub.call(lambda: hub.hub.radius)
        assert clearance > radius * 0.9, clearance
    finally:
        topic.publish(roslibpy.Message(grid_msg((0, 0, 0, 0))))  # leave the module's hub clear
        wait_for(lambda: hub.call(lambda: len(hub.hub.engine.world.polygons)) == base, 5, "clear")
        feeder.stop()
        ros.close()


def test_the_whatif_world_is_the_scenarios_with_the_sensed_obstacles():
    """What the what-if service simulates in (twin/environment.world_with, as the tick's
    planner gets it): the scenario's walls, plus the sensed polygons clipped to its bounds."""
    from xrdt.sim.scenario import load_scenario
    from xrdt.twin.environment import world_with

    base = load_scenario("corridor").sample(0, peds=0).world
    assert world_with(base, ()) is base
    block = np.array([[5.0, -0.3], [5.6, -0.3], [5.6, 0.3], [5.0, 0.3]])
    beyond = np.array([[100.0, 0.0], [101.0, 0.0], [101.0, 1.0]])  # outside the corridor
    w = world_with(base, (block, beyond))
    assert len(w.polygons) == len(base.polygons) + 1
    assert float(w.sdf(np.array([[5.3, 0.0]]))[0]) < 0 < float(base.sdf(np.array([[5.3, 0.0]]))[0])
