"""Fixtures of the twin tests: a hub in a background thread (loopback, a free port)."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from xrdt.twin.config import HubConfig
from xrdt.twin.hub import HubThread


@pytest.fixture(scope="module")
def hub() -> Iterator[HubThread]:
    # People dropped 2 s after they were last seen, so one test's person does not hold the
    # next test's robot for the default 5 s.
    # The engine in a thread (quicker to start); `xrdt serve`, the default, plans in a child
    # process (test_live.py, test_recording_replay.py's SIGKILL test).
    cfg = HubConfig(
        port=0,
        scenario="corridor",
        seed=0,
        watchdog={"forget_after": 2.0},
        tick_process=False,
        insecure_local=True,
    )
    with HubThread(cfg) as h:
        yield h
