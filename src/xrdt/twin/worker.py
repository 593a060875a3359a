"""The tick engine in its own process, so planning never waits for the hub's I/O.

The hub's event loop parses, validates and relays every message; in one process its Python work
and the planner's share the GIL, and under a message flood every planner op waited for it (tick
p99 10x the quiet run in benchmarks/hub_fuzz.py). Here the engine lives in a spawned process: a
snapshot goes down a pipe, the tick's output comes back. The engine's state (warm start, tracks)
stays in that process, so the ticks are the same as in one process, and `xrdt replay` (which
steps a `TickEngine` directly) reproduces them.
"""

from __future__ import annotations

import asyncio
import contextlib
import multiprocessing as mp
from multiprocessing.connection import Connection
from typing import Any

from xrdt.twin.config import HubConfig
from xrdt.twin.state import Snapshot
from xrdt.twin.tick import TickEngine, TickOutput


def _serve(cfg_json: str, conn: Connection) -> None:
    try:
        engine = TickEngine(HubConfig.model_validate_json(cfg_json))
        engine.warm_up()  # "ready" means: it has planned once
    except Exception as exc:  # the hub says why and stops
        conn.send(f"{type(exc).__name__}: {exc}")
        return
    conn.send("ready")
    while True:
        try:
            snap = conn.recv()
        except (EOFError, OSError):  # the hub is gone
            return
        if snap is None:
            return
        try:
            conn.send(engine.step(snap))
        except Exception as exc:  # reported to the hub, which holds the robot
            conn.send(exc)


class TickProcess:
    """`step(snapshot)` in a child process: `await step_async(snapshot)` on the hub's event
    loop, or the blocking `step` from any thread."""

    def __init__(self, cfg: HubConfig, timeout: float = 300.0, wait: bool = True) -> None:
        """wait: block until the child has built its engine (else `await started()` does;
        the hub listens meanwhile and reports `ready: false`)."""
        ctx = mp.get_context("spawn")
        self._conn, child = ctx.Pipe()
        self.timeout = timeout
        self.proc = ctx.Process(
            target=_serve, args=(cfg.model_dump_json(), child), daemon=True, name="xrdt-tick"
        )
        self.proc.start()
        child.close()
        if wait:
            if not self._conn.poll(timeout):
                self.close()
                raise RuntimeError(f"the tick process did not start within {timeout:.0f} s")
            self._check(self._conn.recv())

    @staticmethod
    def _check(msg: Any) -> None:
        if msg != "ready":
            raise RuntimeError(f"the tick process failed to start: {msg}")

    async def started(self) -> None:
        """Wait (on the event loop) until the child has built its engine; RuntimeError if it
        fails or takes longer than `timeout`."""
        loop = asyncio.get_running_loop()
        done: asyncio.Future[Any] = loop.create_future()
        fd = self._conn.fileno()

        def readable() -> None:
            loop.remove_reader(fd)
            if not done.done():
                try:
                    done.set_result(self._conn.recv())
                except (EOFError, OSError) as exc:
                    code = self.proc.exitcode
                    done.set_exception(
                        RuntimeError(f"the tick process exited (code {code}) while starting: {exc}")
                    )

        loop.add_reader(fd, readable)
        try:
            msg = await asyncio.wait_for(done, self.timeout)
        except TimeoutError:
            raise RuntimeError(
                f"the tick process did not start within {self.timeout:.0f} s"
            ) from None
        finally:
            loop.remove_reader(fd)
        self._check(msg)

    def step(self, snap: Snapshot) -> TickOutput:
        self._conn.send(snap)
        return self._result(self._conn.recv())

    async def step_async(self, snap: Snapshot) -> TickOutput:
        """The tick, its result read by the event loop when the pipe is readable. A worker
        thread blocked in `recv` instead had to win the GIL from the loop thread to return
        (up to the 5 ms switch interval, several times per tick under a message flood)."""
        loop = asyncio.get_running_loop()
        done: asyncio.Future[Any] = loop.create_future()
        fd = self._conn.fileno()

        def readable() -> None:
            loop.remove_reader(fd)
            if done.done():
                return
            try:
                done.set_result(self._conn.recv())
            except (EOFError, OSError) as exc:
                done.set_exception(RuntimeError(f"the tick process is gone: {exc!r}"))

        self._conn.send(snap)
        loop.add_reader(fd, readable)
        try:
            return self._result(await done)
        finally:
            loop.remove_reader(fd)

    @staticmethod
    def _result(out: Any) -> TickOutput:
        if isinstance(out, Exception):
            raise out
        return out

    def close(self) -> None:
        with contextlib.suppress(OSError, ValueError):
            self._conn.send(None)
        self.proc.join(timeout=5)
        if self.proc.is_alive():
            self.proc.kill()
