"""The what-if simulation (twin/whatif.py), the strategies (twin/strategies.py) and the offline
`xrdt whatif --record FILE --at T`."""

from __future__ import annotations

import json
import time

import numpy as np
import pytest

from xrdt.planning import MPPIConfig
from xrdt.sim.scenario import load_scenario
from xrdt.twin.strategies import (
    DEFAULT_STRATEGIES,
    GoalPolicy,
    Strategy,
    by_name,
    load_strategies,
)
from xrdt.twin.whatif import TwinView, WhatIfConfig, mean_ci, proportion_ci, run_whatif

WORLD = load_scenario("corridor").sample(0, peds=2).world
SHIPPED = list(DEFAULT_STRATEGIES)


def _view(people: bool = True) -> TwinView:
    """The corridor twin: the robot at its start, two people walking towards it (a linear
    prediction with growing covariance)."""
    ts = 0.1 * np.arange(1, 41)
    if people:
        start = np.array([[7.0, 0.5], [9.0, -0.45]])
        vel = np.array([[-1.2, 0.0], [-1.1, 0.0]])
        mean = start[:, None] + vel[:, None] * ts[None, :, None]
        cov = np.zeros((2, 40, 2, 2))
        cov[..., 0, 0] = cov[..., 1, 1] = (0.05 + 0.1 * ts) ** 2
    else:
        start, mean, cov = np.zeros((0, 2)), np.zeros((0, 40, 2)), np.zeros((0, 40, 2, 2))
    return TwinView(t=0.0, robot=np.zeros(5), goal=np.array([8.0, 0.0]), people=start, mean=mean,
                    cov=cov, track_ids=list(range(len(start))), world=WORLD)  # fmt: skip


def test_every_strategy_is_simulated_ranked_with_intervals():
    cfg = WhatIfConfig(rollouts=3, duration=3.0, seed=3)
    res = run_whatif(_view(), SHIPPED[:3], cfg, MPPIConfig())
    assert [o.rank for o in res.outcomes] == [1, 2, 3]
    assert [o.score for o in res.outcomes] == sorted(o.score for o in res.outcomes)
    for o in res.outcomes:
        for iv in (o.time_to_goal, o.min_distance, o.contact, o.people_delay):
            assert iv.lo <= iv.mean <= iv.hi
        assert o.times.shape == (3,) and o.path.shape == (7, 2)
        assert o.person in (0, 1) and o.crossing is not None
    # The same seed, the same answer.
    again = run_whatif(_view(), SHIPPED[:3], cfg, MPPIConfig())
    assert [o.time_to_goal for o in again.outcomes] == [o.time_to_goal for o in res.outcomes]
    d = res.as_dict()
    assert [s["name"] for s in d["strategies"]] == [o.strategy.name for o in res.outcomes]


def test_an_empty_corridor_is_driven_at_speed_by_every_strategy():
    view = _view(people=False)
    view.goal = np.array([4.0, 0.0])
    res = run_whatif(view, SHIPPED, WhatIfConfig(rollouts=2, duration=7.0), MPPIConfig())
    for o in res.outcomes:
        assert o.reached == 1.0
        # 4 m at the Husky's 1 m/s, with the start and the slow-down at the goal
        assert 3.8 < o.time_to_goal.mean < 6.5, (o.strategy.name, o.time_to_goal)
        assert o.contact.mean == 0.0 and o.person is None


def test_a_moving_robot_is_cloned_moving():
    """The clone starts at the robot's velocity (`MPPIPlanner.warm_start`), not from rest: a
    robot driving at 1 m/s covers its first half second at speed."""
    rest, moving = _view(people=False), _view(people=False)
    moving.robot = np.array([0.0, 0.0, 0.0, 1.0, 0.0])
    cfg = WhatIfConfig(rollouts=2, duration=2.0)
    first = {}
    for name, view in (("rest", rest), ("moving", moving)):
        res = run_whatif(view, SHIPPED[:1], cfg, MPPIConfig())
        first[name] = float(res.outcomes[0].path[1, 0])  # x after 0.5 s
    print(f"\nx after 0.5 s: from rest {first['rest']:.2f} m, at 1 m/s {first['moving']:.2f} m")
    assert first["moving"] > 0.4 and first["moving"] > first["rest"] + 0.1


def test_warm_start_checks_its_shape():
    from xrdt.planning import HAMPPI

    p = HAMPPI(MPPIConfig(num_samples=32), batch=3)
    p.warm_start([2.0, 0.1])  # every problem, clamped to v_max
    assert p.last_control[:, 0].tolist() == [1.0, 1.0, 1.0]
    assert p.U.shape == (3, MPPIConfig().horizon, 2) and float(p.U[1, -1, 1]) == pytest.approx(0.1)
    with pytest.raises(ValueError, match=r"control must have shape \(2,\) or \(3, 2\)"):
        p.warm_start(np.zeros((2, 2)))


def test_a_person_drawn_walking_towards_a_wall_walks_on_along_it():
    """A drawn velocity 5° off the corridor's axis meets the wall's 0.4 m clearance after a few
    metres; the person then walks on along the wall rather than standing there."""
    from xrdt.twin.whatif import _route

    a = np.radians(175.0)  # towards the upper wall (y = 1.25)
    route = _route(WORLD, np.array([8.0, 0.5]), np.array([np.cos(a), np.sin(a)]), 12.0)
    assert route.shape == (2, 2)
    assert route[0, 0] > 2.0 and route[1, 0] < -2.0  # on well past the wall's first contact
    assert float(WORLD.sdf(route[:1]).numpy()[0]) >= 0.39  # kept clear of the wall
    assert route[1, 1] == pytest.approx(route[0, 1], abs=0.01)  # along it
    straight = _route(WORLD, np.array([8.0, 0.0]), np.array([-1.0, 0.0]), 6.0)
    assert straight.shape == (1, 2) and straight[0] == pytest.approx([2.0, 0.0])


def test_the_intervals():
    iv = mean_ci(np.array([1.0, 2.0, 3.0, 4.0]))
    assert iv.mean == 2.5 and iv.lo == pytest.approx(2.5 - 2.0540, abs=1e-3)  # t(0.975, 3)
    p = proportion_ci(0, 16)
    assert p.mean == 0.0 and p.lo == 0.0 and 0.17 < p.hi < 0.21  # Wilson: 0.194


def test_yield_waits_at_the_kept_to_side_and_follow_keeps_behind():
    robot = np.array([[1.0, 0.0, 0.0]])
    goal = np.array([12.0, 0.0])
    coming = (np.array([[[5.0, 0.4]]]), np.array([[[-1.2, 0.0]]]))
    y = GoalPolicy(by_name(SHIPPED, "yield"), 1, WORLD, 0.5)
    g = y.goals(robot, goal, *coming)
    assert y.local[0] and g[0, 1] < -0.4 and abs(g[0, 0] - 1.0) < 1e-9 and g[0, 2] == 0.0
    # Keeping left: the waiting pose is on the left.
    left = Strategy(name="yield_left", behaviour="yield",
                    planner={"cost_params": {"lane": {"side": "left"}}})  # fmt: skip
    assert GoalPolicy(left, 1, WORLD, 0.5).goals(robot, goal, *coming)[0, 1] > 0.4
    # Once the person has passed, the robot's own goal again.
    passed = (np.array([[[0.0, 0.4]]]), np.array([[[-1.2, 0.0]]]))
    g = y.goals(robot, goal, *passed)
    assert not y.local[0] and g[0, 0] == 12.0 and np.isnan(g[0, 2])
    f = GoalPolicy(by_name(SHIPPED, "follow"), 1, WORLD, 0.5)
    ahead = (np.array([[[5.0, 0.2]]]), np.array([[[0.8, 0.0]]]))
    g = f.goals(robot, goal, *ahead)
    assert f.local[0] and g[0, 0] == pytest.approx(3.5) and f.person[0] == 0
    g = f.goals(robot, goal, *coming)  # nobody walks the robot's way: its own goal
    assert not f.local[0] and g[0, 0] == 12.0


def test_a_strategy_file_adds_and_is_checked(tmp_path):
    good = tmp_path / "s.yaml"
    good.write_text(
        "strategies:\n"
        "  - name: cautious\n"
        "    description: slower, wider margin\n"
        "    planner: {risk: {sigma: 0.01}, cost_params: {pedestrian: {margin: 0.6}}}\n"
    )
    got = load_strategies(good)
    assert [s.name for s in got] == ["pass_right", "pass_left", "yield", "follow", "cautious"]
    cfg = got[-1].planner_config(MPPIConfig())
    assert cfg.risk.sigma == 0.01 and cfg.cost_params["pedestrian"].margin == 0.6
    dup = tmp_path / "d.yaml"
    dup.write_text("strategies:\n  - {name: yield}\n")
    with pytest.raises(ValueError, match=r"unique, \['yield'\] appear twice"):
        load_strategies(dup)
    bad = tmp_path / "b.yaml"
    bad.write_text("strategies:\n  - {name: odd, planner: {risk: {sigma: 2.0}}}\n")
    with pytest.raises(ValueError, match="strategy 'odd': bad planner override"):
        load_strategies(bad)


def test_whatif_offline_on_a_recording(tmp_path):
    """A recording of a hub with a robot, two tracked people and a goal; `xrdt whatif
    --record FILE --at T` simulates from the twin it held then."""
    from twin_helpers import OdomFeeder, Walkers, connect, goal_msg, roslibpy, wait_for

    from xrdt.twin.config import HubConfig
    from xrdt.twin.hub import HubThread

    rec = tmp_path / "session.mcap"
    cfg = HubConfig(port=0, scenario="corridor", peds=2, tick_process=False, insecure_local=True)
    with HubThread(cfg, record=rec) as h:
        ros = connect(h.port)
        try:
            feeder = OdomFeeder(ros, 0.0, 0.0).start()
            with Walkers(ros):
                goal = roslibpy.Topic(ros, "/xrdt/goal", "geometry_msgs/msg/PoseStamped")
                goal.advertise()
                time.sleep(0.3)
                goal.publish(roslibpy.Message(goal_msg(14.0, 0.0)))
                wait_for(lambda: h.call(lambda: h.hub.ticks) > 25, 20, "25 ticks")
            feeder.stop()
        finally:
            ros.close()
    from typer.testing import CliRunner

    from xrdt.cli import app

    runner = CliRunner()
    out = tmp_path / "whatif.json"
    args = ["whatif", "--record", str(rec), "--at", "2.0", "--rollouts", "2", "--duration", "4",
            "--out", str(out)]  # fmt: skip
    done = runner.invoke(app, args)
    assert done.exit_code == 0, done.output
    assert "what-if at t = 2 s" in done.output
    res = json.loads(out.read_text())
    assert {s["name"] for s in res["strategies"]} == {"pass_right", "pass_left", "yield", "follow"}
    assert len(res["strategies"]) == 4 and res["rollouts"] == 2
    assert {s["person"] for s in res["strategies"]} <= {0, 1}
    late = runner.invoke(app, [*args[:4], "999", *args[5:]])
    assert late.exit_code != 0 and "outside the recording" in late.output.replace("\n", " ")
    missing = runner.invoke(app, ["whatif", "--record", str(tmp_path / "none.mcap"), "--at", "1"])
    # (rich wraps the message at the runner's width)
    assert missing.exit_code != 0 and "none.mcap" in missing.output.replace("\n", "")
