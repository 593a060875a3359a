"""Where trials run: an executor maps a picklable function over items and yields each result as it
finishes. `local` is a process pool on this machine (the default); `ray` sends the same calls to a
Ray cluster (`--executor ray --address HOST:PORT`), or to a Ray started for this run on loopback.

A trial's result depends only on its Job (every random draw is seeded from the trial seed, and each
worker runs torch on one thread), so every executor gives the same rows for the same jobs.

    ex = EXECUTORS.get("local")(workers=2)
    for index, row in ex.map(run_job, jobs):
        ...
"""

from __future__ import annotations

import os
import socket
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from typing import Any, Protocol

from xrdt.catalog import EXECUTORS as _EXECUTORS


class Executor(Protocol):
    """Runs `fn(item)` for every item; `map` yields (index into items, result) in completion
    order. A failed call raises its exception out of `map`."""

    name: str
    workers: int  # parallel calls (for progress text and projections)

    def map(self, fn: Callable[[Any], Any], items: Sequence[Any]) -> Iterator[tuple[int, Any]]: ...


def default_workers() -> int:
    return max(1, os.cpu_count() or 1)


class LocalExecutor:
    """A process pool of `workers` processes (0: one per core; 1: in this process)."""

    name = "local"

    def __init__(self, workers: int = 0, address: str | None = None) -> None:
        if address:
            raise ValueError("--address applies to --executor ray only")
        if workers < 0:
            raise ValueError(
                f"--workers must be 0 (one per core) or a positive count, got {workers}"
            )
        self.workers = workers or default_workers()

    def map(self, fn: Callable[[Any], Any], items: Sequence[Any]) -> Iterator[tuple[int, Any]]:
        if self.workers <= 1 or len(items) <= 1:
            for i, item in enumerate(items):
                yield i, fn(item)
            return
        with ProcessPoolExecutor(max_workers=min(self.workers, len(items))) as ex:
            pending = {ex.submit(fn, item): i for i, item in enumerate(items)}
            while pending:
                done, _ = wait(pending, return_when=FIRST_COMPLETED)
                for f in done:
                    yield pending.pop(f), f.result()


def _loopback(address: str | None) -> bool:
    host = (address or "127.0.0.1").rsplit(":", 1)[0].strip("[]")
    return host in ("127.0.0.1", "localhost", "::1")


def _check_reachable(address: str, timeout: float = 5.0) -> None:
    """ValueError unless HOST:PORT accepts a TCP connection (Ray itself retries for minutes)."""
    if address == "auto" or ":" not in address:
        return
    host, port = address.rsplit(":", 1)
    try:
        with socket.create_connection((host.strip("[]"), int(port)), timeout=timeout):
            pass
    except (OSError, ValueError) as exc:
        raise ValueError(f"cannot reach a Ray cluster at {address!r}: {exc}") from exc


class RayExecutor:
    """Ray tasks, one CPU each. `address`: a running cluster's GCS address (HOST:PORT, or "auto");
    None starts a Ray on this machine for the run, bound to loopback, and stops it after.

    Ray 2.52+ with token authentication needs the cluster's token in this process's environment
    (`RAY_AUTH_MODE=token` and `RAY_AUTH_TOKEN` or `RAY_AUTH_TOKEN_PATH`; see
    https://docs.ray.io/en/latest/ray-security/token-auth.html). The workers import xrdt: on a
    cluster, install it on every node (or pass a runtime_env through RAY_RUNTIME_ENV)."""

    name = "ray"

    def __init__(self, workers: int = 0, address: str | None = None) -> None:
        if workers < 0:
            raise ValueError(
                f"--workers must be 0 (all the cluster's CPUs) or positive, got {workers}"
            )
        if _loopback(address):
            # Ray binds its servers to the machine's routable address unless it runs in its
            # single-machine mode (the one it uses on macOS and Windows): a run on this machine
            # must listen on loopback only. Read when ray is imported, so set before.
            os.environ.setdefault("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")
        try:
            import ray
        except ImportError as exc:
            raise ImportError(
                "--executor ray needs Ray: pip install 'xrdt[ray]' (or pip install ray)"
            ) from exc
        self._ray = ray
        self.address = address
        self._started = False
        if not ray.is_initialized():
            kwargs: dict[str, Any] = {"log_to_driver": False, "configure_logging": False}
            if address:
                _check_reachable(address)
                kwargs["address"] = address
            else:
                kwargs.update(num_cpus=workers or default_workers(), include_dashboard=False)
            try:
                ray.init(**kwargs)
            except ConnectionError as exc:
                raise ValueError(f"cannot reach a Ray cluster at {address!r}: {exc}") from exc
            self._started = True
        cpus = int(ray.cluster_resources().get("CPU", 1))
        self.workers = min(workers, cpus) if workers else cpus

    def map(self, fn: Callable[[Any], Any], items: Sequence[Any]) -> Iterator[tuple[int, Any]]:
        ray = self._ray
        remote = ray.remote(num_cpus=1, max_retries=0)(fn)
        todo = deque(enumerate(items))
        running: dict[Any, int] = {}
        try:
            while todo or running:
                # Bounded submission: results stream back while later trials wait their turn.
                while todo and len(running) < 2 * self.workers:
                    i, item = todo.popleft()
                    running[remote.remote(item)] = i
                done, _ = ray.wait(list(running), num_returns=1)
                for ref in done:
                    yield running.pop(ref), ray.get(ref)
        finally:
            for ref in running:
                ray.cancel(ref, force=True)

    def close(self) -> None:
        if self._started:
            self._ray.shutdown()
            self._started = False


EXECUTORS = _EXECUTORS  # `xrdt.catalog.EXECUTORS`


def make_executor(name: str = "local", workers: int = 0, address: str | None = None) -> Executor:
    """The executor `name` with `workers` parallel calls (0: every core / cluster CPU)."""
    return EXECUTORS.get(name)(workers=workers, address=address)


def close(executor: Executor) -> None:
    """Release what the executor started (a local Ray)."""
    fn = getattr(executor, "close", None)
    if fn is not None:
        fn()
