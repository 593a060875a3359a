"""Start-up: the hub listens while its tick process builds the planner; /health says
`ready: false` and the robot is held ("planner starting") until it has planned once; a tick
process that cannot start stops the hub with the reason."""

from __future__ import annotations

import asyncio
import json
import urllib.request
from typing import ClassVar

import pytest

from xrdt.twin import hub as hub_module
from xrdt.twin.config import HubConfig
from xrdt.twin.tick import TickEngine


class GatedEngine:
    """Stands for the tick process: `started()` returns when the test opens the gate (or
    raises what the test gives it); the ticks are a real in-process engine's."""

    made: ClassVar[list[GatedEngine]] = []

    def __init__(self, cfg: HubConfig, timeout: float = 300.0, wait: bool = True) -> None:
        assert not wait  # the hub does not block on it
        GatedEngine.made.append(self)
        self.engine = TickEngine(cfg)
        self.gate = asyncio.Event()
        self.error: Exception | None = None

    async def started(self) -> None:
        await self.gate.wait()
        if self.error is not None:
            raise self.error

    async def step_async(self, snap):
        return self.engine.step(snap)

    def close(self) -> None:
        pass


def _health(port: int) -> dict:
    with urllib.request.urlopen(f"http://127.0.0.1:{port}/health", timeout=5) as r:
        return json.loads(r.read())


async def _get(port: int) -> dict:
    return await asyncio.get_running_loop().run_in_executor(None, _health, port)


@pytest.fixture
def gated(monkeypatch):
    monkeypatch.setattr(hub_module, "TickProcess", GatedEngine)
    return HubConfig(port=0, peds=0, insecure_local=True, tick_process=True)


def test_health_answers_at_once_and_is_ready_once_the_planner_is(gated):
    async def main() -> None:
        hub = hub_module.Hub(gated)
        await hub.start()
        try:
            first = await _get(hub.port)
            assert first["ok"] is True and first["ready"] is False
            await asyncio.sleep(0.5)  # ticks come due meanwhile: each holds, none is planned
            assert hub.ticks == 0 and hub.held and hub.reasons == ["planner starting"]
            assert hub.status()["ready"] is False
            hub.engine.gate.set()
            for _ in range(200):
                if (await _get(hub.port))["ready"]:
                    break
                await asyncio.sleep(0.05)
            assert (await _get(hub.port))["ready"] is True
            for _ in range(200):  # and it ticks: the watchdog's own reasons from now on
                if hub.ticks > 0:
                    break
                await asyncio.sleep(0.05)
            assert hub.ticks > 0 and "planner starting" not in hub.reasons
        finally:
            await hub.stop()

    asyncio.run(main())


def test_a_tick_process_that_cannot_start_stops_the_hub_saying_why(gated):
    async def main() -> None:
        GatedEngine.made.clear()
        task = asyncio.ensure_future(hub_module.run_hub(gated))
        for _ in range(400):  # the hub that run_hub made, once it listens
            if GatedEngine.made:
                break
            await asyncio.sleep(0.02)
        (engine,) = GatedEngine.made
        engine.error = RuntimeError("the tick process exited (code 1) while starting: boom")
        engine.gate.set()
        with pytest.raises(ValueError, match=r"the hub could not plan: .*boom"):
            await asyncio.wait_for(task, 30)

    asyncio.run(main())
