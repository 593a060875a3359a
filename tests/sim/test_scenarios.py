import numpy as np
import pytest

from xrdt.sim.scenario import list_scenarios, load_scenario

REQUIRED = {"corridor", "corridor_overtake", "t_junction", "group", "sudden_stop", "dense", "room"}


def test_every_shipped_scenario_loads_and_samples():
    assert REQUIRED <= set(list_scenarios())
    for name in list_scenarios():
        spec = load_scenario(name)
        trial = spec.sample(0)
        assert trial.world.polygons and len(trial.walkers) == len(spec.pedestrians)
        # Nobody starts inside a wall.
        for w in trial.walkers:
            assert float(trial.world.sdf(w.start[None])[0]) > w.radius


def test_sampling_is_seeded_and_ped_count_selectable():
    spec = load_scenario("corridor")
    a, b, c = spec.sample(3), spec.sample(3), spec.sample(4)
    assert np.array_equal(a.walkers[0].start, b.walkers[0].start)
    assert not np.array_equal(a.walkers[0].start, c.walkers[0].start)
    assert len(spec.sample(0, peds=1).walkers) == 1
    with pytest.raises(ValueError, match="defines 2 pedestrians, asked for 5"):
        spec.sample(0, peds=5)


def test_dense_has_four_to_six_people():
    assert 4 <= len(load_scenario("dense").pedestrians) <= 6


@pytest.mark.parametrize(
    "text,field",
    [
        ("name: x\nworld: {}\nrobot: {start: [0, 0], goal: [1, 0]}\n", "robot.start"),
        (
            "name: x\nworld: {}\nrobot: {start: [0, 0, 0], goal: [1, 0]}\n"
            "pedestrians: [{start: [1, 1], goals: []}]\n",
            "pedestrians.0.goals",
        ),
        (
            "name: x\nworld: {polygons: [[[0, 0], [1, 0]]]}\n"
            "robot: {start: [0, 0, 0], goal: [1, 0]}\n",
            "world.polygons",
        ),
        (
            "name: x\nworld: {}\nrobot: {start: [0, 0, 0], goal: [1, 0]}\nspeed_limit: 3\n",
            "speed_limit",
        ),
    ],
)
def test_malformed_scenario_names_the_field(tmp_path, text, field):
    f = tmp_path / "bad.yaml"
    f.write_text(text)
    with pytest.raises(ValueError, match=field.replace(".", r"\.")):
        load_scenario(f)


def test_unknown_and_missing_scenarios():
    with pytest.raises(ValueError, match="unknown scenario 'nowhere'"):
        load_scenario("nowhere")
    with pytest.raises(FileNotFoundError):
        load_scenario("/tmp/definitely-missing.yaml")


BASE = """
name: t
world: {corridor: {length: 20.0, width: 2.5, x0: -2.0}}
robot: {start: [0.0, 0.0, 0.0], goal: [12.0, 0.0]}
pedestrians:
  - {start: [10.0, 0.5], goals: [[-3.0, 0.5]], speed: 1.3}
"""


@pytest.mark.parametrize(
    ("old", "new", "match"),
    [
        ("start: [0.0, 0.0, 0.0]", "start: [.nan, 0.0, 0.0]", r"robot\.start\.0"),
        ("speed: 1.3", "speed: .inf", r"pedestrians\.0\.speed"),
        (
            "speed: 1.3}",
            "speed: 1.3}\nrandomise: {ped_speed: 1.5}",
            r"pedestrians\.0\.speed 1\.3 ±",
        ),
        ("speed: 1.3}", "speed: 2.9}\nrandomise: {ped_speed: 0.2}", r"allowed range"),
    ],
)
def test_non_finite_values_and_speed_ranges_fail_at_load(tmp_path, old, new, match):
    f = tmp_path / "s.yaml"
    f.write_text(BASE.replace(old, new))
    with pytest.raises(ValueError, match=match):
        load_scenario(f)


@pytest.mark.parametrize(
    ("old", "new", "match"),
    [
        ("start: [0.0, 0.0, 0.0]", "start: [0.0, 1.3, 0.0]", r"robot\.start .*inside a wall"),
        ("goal: [12.0, 0.0]", "goal: [12.0, -1.2]", r"robot\.goal .* cannot be reached"),
        ("start: [10.0, 0.5]", "start: [10.0, 1.4]", r"pedestrians\.0\.start .* obstacle"),
        ("start: [10.0, 0.5]", "start: [0.3, 0.2]", r"pedestrians\.0\.start .* overlaps the robot"),
        # A via point under the robot at its start: reachable only once the robot has left.
        (
            "goals: [[-3.0, 0.5]]",
            "goals: [[0.5, 0.4], [-3.0, 0.5]]",
            r"pedestrians\.0\.goals\.0 \(0\.50, 0\.40\) lies under the robot",
        ),
    ],
)
def test_impossible_trials_are_errors_naming_field_and_seed(tmp_path, old, new, match):
    f = tmp_path / "s.yaml"
    f.write_text(BASE.replace(old, new))
    spec = load_scenario(f)
    with pytest.raises(ValueError, match=match) as exc:
        spec.sample(7)
    assert "trial seed 7" in str(exc.value)


def test_randomised_draws_are_checked_per_trial(tmp_path):
    """A start 0.45 m from the wall is fine, ± 0.2 m of randomisation is not for every seed."""
    f = tmp_path / "s.yaml"
    f.write_text(
        BASE.replace("start: [10.0, 0.5]", "start: [10.0, 0.8]")
        + "randomise: {ped_start: [0.0, 0.2]}\n"
    )
    spec = load_scenario(f)
    errors = []
    for seed in range(20):
        try:
            spec.sample(seed)
        except ValueError as exc:
            errors.append(str(exc))
    assert 0 < len(errors) < 20 and all("pedestrians.0.start" in e for e in errors)


def test_a_leg_through_an_obstacle_is_an_error_naming_the_leg(tmp_path):
    """People steer straight at each goal: a leg through a table strands them against it."""
    f = tmp_path / "s.yaml"
    room = BASE.replace(
        "world: {corridor: {length: 20.0, width: 2.5, x0: -2.0}}",
        "world: {polygons: [[[4.0, -0.5], [5.0, -0.5], [5.0, 0.5], [4.0, 0.5]]]}",
    )
    ok = room.replace("goals: [[-3.0, 0.5]]", "goals: [[4.5, 1.5], [-3.0, 1.5]]")
    bad = room.replace("goals: [[-3.0, 0.5]]", "goals: [[7.0, 0.0], [2.0, 0.0], [-3.0, 0.5]]")
    f.write_text(ok)
    load_scenario(f).sample(0)
    f.write_text(bad)
    with pytest.raises(
        ValueError,
        match=r"pedestrians\.0: the straight leg from goals\.0 .* "
        r"to goals\.1 .* crosses an obstacle",
    ) as exc:
        load_scenario(f).sample(3)
    assert "trial seed 3" in str(exc.value)
