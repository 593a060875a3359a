"""Closed-loop runs of HA-MPPI in a corridor (scripted constant-velocity people)."""

import numpy as np
import pytest
import torch

from xrdt.geometry import World
from xrdt.planning import HAMPPI, MPPIConfig, VanillaMPPI
from xrdt.sim import ScriptedPedestrians, run_episode

CFG = MPPIConfig(num_samples=512)
# People here walk scripted straight lines and never yield, so the corridor is wider than the
# paper's 2.5 m: with the Kalman filter's isotropic uncertainty a non-yielding person blocks a
# 2.5 m corridor for a 1 m wide robot under the chance constraint (README, Limitations).
DEMO_CORRIDOR_WIDTH = 3.5


def _corridor(obstacles=()):
    return World.corridor(length=22.0, width=DEMO_CORRIDOR_WIDTH, x0=-2.0, obstacles=obstacles)


@pytest.mark.parametrize("cls", [VanillaMPPI, HAMPPI])
def test_reaches_goal_in_empty_corridor(cls):
    world = _corridor()
    res = run_episode(cls(CFG, world=world, seed=0), [0, 0, 0], [12, 0], max_time=25)
    assert res.outcome == "goal"
    assert res.duration < 16.0  # 12 m at up to 1 m/s, with acceleration and a gentle start
    assert res.mean_speed > 0.8


def test_passes_static_obstacle():
    box = World.box((5.0, 0.2), (1.0, 1.2))
    world = _corridor([box])
    res = run_episode(HAMPPI(CFG, world=world, seed=0), [0, 0, 0], [12, 0], max_time=30)
    assert res.outcome == "goal"
    clearance = world.sdf(res.robot[:, :2]).min().item() - 0.5
    assert clearance > 0.0


@pytest.mark.slow
@pytest.mark.parametrize(
    "starts,vels",
    [
        ([[8.0, 0.5]], [[-1.2, 0.0]]),
        ([[8.0, 0.6], [12.0, -0.6]], [[-1.2, 0.0], [-1.0, 0.0]]),
    ],
    ids=["one", "two"],
)
def test_passes_oncoming_people_without_contact_over_seeds(starts, vels):
    # Scripted people never yield. The defaults rely on people avoiding a robot that keeps right
    # and holds still (passive safety, the lane convention); with them the robot is walked into
    # by the person in its lane (seed 0 of "two": person 1 at 10.3 s, README Limitations). A robot
    # among people who never yield has to evade them itself: neither convention.
    cfg = CFG.model_copy(deep=True)
    cfg.risk.passive_safety = False
    cfg.costs = [c for c in cfg.costs if c != "lane"]
    world = _corridor()
    peds = ScriptedPedestrians(starts, vels)
    for seed in range(3):
        res = run_episode(
            HAMPPI(cfg, world=world, seed=seed), [0, 0, 0], [15, 0], peds, max_time=40
        )
        assert res.outcome == "goal", f"seed {seed}: {res.outcome}"
        assert res.min_clearance > 0.0, f"seed {seed}: clearance {res.min_clearance:.3f}"
        # The robot really passed them: everyone ends up behind it.
        assert np.all(res.people[-1, :, 0] < res.robot[-1, 0])


def test_results_say_what_was_hit():
    # Walls soft and free (no margin cost, no hard constraint): the robot drives into the box.
    cfg = CFG.model_copy(deep=True)
    cfg.cost_params["obstacle"].hard = False
    cfg.cost_params["obstacle"].weight = 0.0
    cfg.cost_params["obstacle"].collision = 0.0
    cfg.cost_params["goal"].geodesic = False
    cfg.cost_params["preference"].geodesic = False
    world = _corridor([World.box((4.0, 0.0), (0.4, 3.4))])
    res = run_episode(VanillaMPPI(cfg, world=world, seed=0), [0, 0, 0], [8, 0], max_time=10)
    assert res.outcome == "collision" and res.collision_with == "wall"
    assert res.metrics()["collision_with"] == "wall"
    # A scripted person walking into the robot's path at walking speed, unpredicted.
    peds = ScriptedPedestrians([[3.0, 0.0]], [[-1.5, 0.0]])
    res = run_episode(
        VanillaMPPI(cfg, world=_corridor(), seed=0),
        [0, 0, 0],
        [12, 0],
        pedestrians=peds,
        predictor=_Blind(),
        max_time=10,
    )
    assert res.outcome == "collision" and res.collision_with == "person:0"


class _Blind:
    """A predictor that sees nobody."""

    def observe(self, stamp, positions, ego=None):
        pass

    def predict(self, horizon, dt):
        from xrdt.types import Prediction

        return Prediction.empty(horizon)

    def track_ids(self):
        return []


def _doorway_pocket():
    """A robot in front of doorway_meet's 1.6 m doorway, facing away from it (125°): where
    HA-MPPI without turn-then-go samples held until the timeout (issue 12)."""
    from xrdt.sim.scenario import load_scenario

    return load_scenario("doorway_meet").world.build(), [5.5, 0.14, np.radians(125.0)], [12.0, 0.0]


def test_a_robot_facing_away_from_a_doorway_turns_on_the_spot_and_goes_through():
    world, start, goal = _doorway_pocket()
    held = run_episode(
        HAMPPI(CFG.model_copy(update={"turn_samples": 0}), world=world, seed=0),
        start,
        goal,
        max_time=6,
    )
    assert held.outcome == "timeout" and np.linalg.norm(held.robot[-1, :2] - start[:2]) < 0.2
    res = run_episode(HAMPPI(CFG, world=world, seed=0), start, goal, max_time=15)
    assert res.outcome == "goal", res.outcome
    assert res.duration < 11.0


def test_a_robot_that_holds_stands_still_under_actuation_noise():
    """Noise grows with the command ("velocity"): a held robot does not drift; "additive"
    noise turns it even though it is told to stand still."""
    world, start, goal = _doorway_pocket()
    cfg = CFG.model_copy(update={"turn_samples": 0})  # it holds there (previous test)
    drift = {}
    for model in ("velocity", "additive"):
        res = run_episode(
            HAMPPI(cfg, world=world, seed=0),
            start,
            goal,
            max_time=5,
            actuation_noise=(0.02, 0.05),
            actuation_noise_model=model,
        )
        drift[model] = float(np.abs(np.diff(res.robot[:, 2])).sum())
    assert drift["velocity"] < 0.02 and drift["additive"] > 0.1, drift
    with pytest.raises(ValueError, match="actuation_noise_model"):
        run_episode(
            HAMPPI(cfg, world=world, seed=0),
            start,
            goal,
            max_time=0.3,
            actuation_noise=(0.02, 0.05),
            actuation_noise_model="gaussian",
        )


# The cases below are the benchmark trials where a failure was found, run with the fix. The same
# trials without it are in benchmarks/counterfactuals.py (a closed-loop episode each).


def test_waits_in_front_of_a_doorway_and_not_beside_it():
    """`doorway`, seed 1: four people come through the doorway. With the waiting pose
    (planning/passages.py) the robot waits in front of the opening and turns by less than π/2
    while it waits; beside the opening, where the cost terms alone took it with the lane of the
    time (counted everywhere, `along=90`), it had to turn about 80° into it (2.01 rad)."""
    from xrdt.experiments.bench import Job, run_job

    row = run_job(Job("ha-mppi", "doorway", 4, 1))
    assert row["success"] == 1.0 and row["collision_with"] == "", row
    assert row["waiting_turn_rad"] < np.pi / 2 and row["path_ratio"] <= 1.1, row


def test_holds_its_heading_on_the_way_to_a_waiting_pose():
    """`doorway`, seed 7: the robot creeps towards its waiting pose while the first people come
    out; with the ordinary spin cost (2) its heading drifted −0.2 → +0.2 → −0.4 rad on the way
    and the wait turned it by more than π/2 (`PreferenceParams.waiting_spin`, 10)."""
    from xrdt.experiments.bench import Job, run_job

    held = run_job(Job("ha-mppi", "doorway", 4, 7))
    assert held["success"] == 1.0 and held["collision_with"] == "", held
    assert held["waiting_turn_rad"] < 1.0 and held["path_ratio"] <= 1.1, held


def test_keeps_its_lane_while_someone_crosses_at_a_t_junction():
    """`t_junction`, HA-MPPI with XR, seed 3: the person from the side corridor crosses ahead
    and turns the corner towards the robot's half. Counted as coming (`LaneParams.cross`), the
    robot keeps its lane and lets them pass; not counted (the lane term's old rule), it cut
    behind them into the junction's mouth and turned by 2.82 rad."""
    from xrdt.experiments.bench import Job, run_job

    kept = run_job(Job("ha-mppi-xr", "t_junction", 2, 3))
    assert kept["success"] == 1.0 and kept["collision_with"] == "", kept
    assert kept["waiting_turn_rad"] < np.pi / 2 and kept["path_ratio"] <= 1.1, kept


def test_leaves_the_room_door_by_the_short_way():
    """`room`, HA-MPPI, seed 3: the robot starts in the entrance, one person waits in the door
    for it and another at the door post. Standing 0.83 m from the first, every moving step
    violated the chance constraint and only holding did not, so robot and person waited for
    each other for 9.7 s; then the lane term, keeping the entrance's wall on the robot's right,
    sent it round the table's far side (1.20x the shortest path). Leaving a person it is
    already too close to is admissible (`risk.passive_retreat`), and the lane is a corridor's
    (`LaneParams.along`): it takes the short way, in 11.7 s instead of 18.6 s."""
    from xrdt.experiments.bench import Job, run_job

    row = run_job(Job("ha-mppi", "room", 3, 3))
    assert row["success"] == 1.0 and row["collision_with"] == "", row
    assert row["path_ratio"] <= 1.1 and row["waiting_turn_rad"] < np.pi / 2, row
    assert row["robot_duration_s"] < 14.0, row


def test_takes_the_near_side_of_the_table_in_the_room():
    """`room`, nobody there, the robot facing the table's far side (0.6 rad): without the guide
    samples (`planning/guide.py`) it drove round the far side, 1.2x the shortest free path; no
    other sample family bends round the table's near corner."""
    from xrdt.geometry import shortest_free_path
    from xrdt.sim.scenario import load_scenario

    world = load_scenario("room").world.build()
    start, goal = [0.8, 0.0, 0.6], [7.0, -2.0]
    shortest = shortest_free_path(world, start, goal, 0.5)
    ratio = {}
    for guides in (0, 2):
        cfg = CFG.model_copy(update={"guide_samples": guides})
        res = run_episode(HAMPPI(cfg, world=world, seed=0), start, goal, max_time=20)
        assert res.outcome == "goal"
        ratio[guides] = np.linalg.norm(np.diff(res.robot[:, :2], axis=0), axis=1).sum() / shortest
    assert ratio[2] < 1.05 and ratio[0] > 1.15, ratio


def _narrow_corridor_pass(planner: dict, seed: int = 27, until: float = 10.0):
    """`corridor_narrow` (2.0 m) with the benchmark's people, predictor and noise until `until`
    s, by which person 0 has passed the robot that stopped for them: (robot clearance to the
    wall where it held, the least robot-person centre distance)."""
    from xrdt.experiments.bench import BENCH_METHODS, Job
    from xrdt.experiments.predictors import LIVE_PREDICTORS, LiveSetup
    from xrdt.sim.crowds import CROWDS
    from xrdt.sim.scenario import load_scenario

    job = Job("ha-mppi", "corridor_narrow", 2, seed, planner=planner)
    trial = load_scenario(job.scenario).sample(seed, job.peds)
    crowd = CROWDS.get(job.human_model)(trial.walkers, trial.world)
    predictor, _ = LIVE_PREDICTORS.get(job.predictor).build(
        LiveSetup(job.scenario, trial, seed, None)
    )
    planner_ = BENCH_METHODS.get(job.method).planner(trial.world, seed, 1024, planner, "husky")
    ep = job.episode
    res = run_episode(
        planner_,
        trial.start,
        trial.goal,
        crowd,
        world=trial.world,
        predictor=predictor,
        max_time=until,
        sim_dt=ep.sim_dt,
        actuation_noise=ep.actuation_noise,
        observation_noise=ep.observation_noise,
        seed=seed,
    )
    assert res.outcome == "timeout", res.outcome  # still under way, nothing hit
    d = np.linalg.norm(res.people[:, 0] - res.robot[:, :2], axis=1)
    at = int(np.argmin(d))
    wall = float(trial.world.sdf(torch.as_tensor(res.robot[at : at + 1, :2]))[0]) - 0.5
    return wall, float(d[at])


def test_stands_at_the_wall_to_let_someone_pass_in_a_narrow_corridor():
    """`corridor_narrow`, seed 27: the robot stops for the person coming down its side of the
    2 m corridor. Before the steering samples (`MPPIConfig.steer_offsets`) every sample that
    changed the speeds broke the chance constraint, the nominal's arc could not straighten,
    and the robot stood 0.24 m from the wall instead of the lane's 0.1 m; the person squeezed
    past at 0.801 m, 1 mm outside the collision distance (0.8 m; one CPU had it 0.15 mm
    inside). Without them: benchmarks/counterfactuals.py."""
    wall, passed = _narrow_corridor_pass({})
    assert wall < 0.15 and passed > 0.83, (wall, passed)
