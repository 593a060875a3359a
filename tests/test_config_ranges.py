"""Configs refuse values that would hang a step, fail to allocate, make a control NaN or turn a
safety check off (each once accepted silently)."""

from __future__ import annotations

import pytest

from xrdt.planning import MPPIConfig
from xrdt.twin.config import HubConfig


@pytest.mark.parametrize(
    "bad",
    [{"iterations": 10**9}, {"num_samples": 10**9}, {"horizon": 10**9}, {"mc_samples": 10**9},
     {"u_init": (1e308, 0.0)}, {"steer_offsets": (1e308,)}],
)  # fmt: skip
def test_planner_fields_have_a_sane_range(bad):
    with pytest.raises(ValueError, match=next(iter(bad))):
        MPPIConfig(**bad)


@pytest.mark.parametrize(
    "bad",
    [{"watchdog": {"odom_max_age": 1e308}}, {"watchdog": {"person_max_age": 1e9}},
     {"watchdog": {"lost": {"creep_speed": 5.0}}}, {"queue_length": 10**9},
     {"max_connections": 0}, {"max_message_bytes": 10**12}, {"plan_budget": 0.0},
     {"plan_budget": 1.5}, {"anytime": "sometimes"}],
)  # fmt: skip
def test_hub_fields_have_a_sane_range(bad):
    with pytest.raises(ValueError, match=next(iter(bad))):
        HubConfig(**bad)


def test_old_hub_configs_with_forget_after_still_load():
    assert HubConfig(watchdog={"forget_after": 5.0}).watchdog.person_max_age == 0.5
