"""People who vanish in front of the robot, on real processes (`xrdt serve`, `xrdt sim-robot`,
`xrdt sim-headset`, killed with SIGKILL): the robot creeps while they could be near it, and
reaches its goal once an operator clears them (twin/clients/vanish.py). The three variants run
one after another in one test: each starts four processes, and two drills at once on a 2-core
machine would starve the rest of the suite."""

from __future__ import annotations

from xrdt.twin.clients.vanish import VARIANTS, vanish_drill


def test_a_person_who_vanishes_is_not_driven_through(tmp_path):
    for variant in VARIANTS:
        d = vanish_drill(tmp_path / variant, variant)  # the goal (16, 0), beyond the people
        fast = d.max_speed(6.0, 14.0)
        print(f"\n{variant}: max v 6-14 s after the kill {fast:.2f} m/s; lost {d.lost}; "
              f"cleared {d.cleared} at {d.t_clear:.1f} s; reached {d.reached} at {d.t_reached}; "
              f"{d.slow_reasons[:1]}")  # fmt: skip
        assert d.max_speed(-2.0, 0.0) > 0.5, variant  # it was driving at them when they vanished
        assert fast <= 0.3, variant
        assert min(v for t, v in d.commands if 6.0 <= t <= 14.0) >= -0.3, variant
        assert d.slow_reasons and "lost person" in d.slow_reasons[0], variant
        if variant == "one-of-two":  # track ids are first come, first numbered: match by source
            assert set(d.lost.values()) == {"headset/0"}, d.lost
            (lost_id,) = d.lost
            assert d.seen_after_kill - {lost_id}  # the other one is still seen
            assert d.cleared == [lost_id]
        else:
            assert len(d.lost) == 2 and d.cleared == sorted(d.lost), (variant, d.lost)
        assert d.reached, f"{variant}: the goal not reached after the clear: {d.robot[-1]}"
