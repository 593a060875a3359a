"""A small blocking rosbridge client for the simulated robot and headsets.

Our sim clients speak the protocol through a blocking facade over `websockets`' asyncio client
(`clients/blocking.py`: their loops are plain fixed-rate loops, which suits a blocking client, and
all TLS I/O stays on one thread); the protocol tests use stock roslibpy instead, so this client is
never what proves the hub works.
"""

from __future__ import annotations

import json
import logging
import threading
import time
from collections.abc import Callable
from typing import Any

from xrdt.twin.clients.blocking import BlockingWebSocket

log = logging.getLogger("xrdt.client")
Callback = Callable[[dict[str, Any]], None]


class Connection:
    """`with Connection(url) as c: c.advertise(...); c.publish(...); c.subscribe(..., cb)`.

    Callbacks run on the receiver thread. `status` ops from the hub are kept in `errors`."""

    def __init__(
        self,
        url: str,
        open_timeout: float = 10.0,
        wait: float = 0.0,
        token: str | None = None,
        cafile: str | None = None,
    ) -> None:
        """wait: keep retrying a refused connection for this long, s (a client started
        beside a hub that is still starting); token: sent in an `auth` op first; cafile: the
        certificate to trust for wss:// (the hub's self-signed one), else the system's roots."""
        if not url.startswith(("ws://", "wss://")):
            raise ValueError(f"--url must start with ws:// or wss://, got {url!r}")
        t_end = time.monotonic() + wait
        while True:
            try:
                ssl = None
                if url.startswith("wss://"):
                    from xrdt.twin.tls import client_context

                    ssl = client_context(cafile)
                self.ws = BlockingWebSocket(url, open_timeout=open_timeout, max_size=None, ssl=ssl)
                break
            except (OSError, TimeoutError) as exc:
                if time.monotonic() >= t_end:
                    raise ValueError(f"cannot connect to the hub at {url}: {exc}") from exc
                time.sleep(0.2)
        self.url = url
        self.callbacks: dict[str, Callback] = {}
        self.errors: list[str] = []
        self.responses: list[dict[str, Any]] = []  # service_response ops, in arrival order
        self.closed = threading.Event()
        self._lock = threading.Lock()
        self._rx = threading.Thread(target=self._receive, daemon=True, name="xrdt-rx")
        self._rx.start()
        # status ops (why an op was refused) come only to clients that ask for them
        self.send({"op": "set_level", "level": "error"})
        if token:
            self.send({"op": "auth", "token": token})

    def _receive(self) -> None:
        try:
            for raw in self.ws:  # ends when the connection closes
                op = json.loads(raw)
                if op.get("op") == "publish" and op.get("topic") in self.callbacks:
                    try:
                        self.callbacks[op["topic"]](op["msg"])
                    except Exception:
                        log.exception("callback of %s failed", op["topic"])
                elif op.get("op") == "service_response":
                    self.responses.append(op)
                elif op.get("op") == "status":
                    self.errors.append(str(op.get("msg")))
                    log.warning("hub: %s", op.get("msg"))
        finally:
            self.closed.set()

    def send(self, op: dict[str, Any]) -> None:
        with self._lock:
            self.ws.send(json.dumps(op, separators=(",", ":"), allow_nan=False))

    def advertise(self, topic: str, type_name: str) -> None:
        self.send({"op": "advertise", "topic": topic, "type": type_name})

    def publish(self, topic: str, msg: dict[str, Any]) -> None:
        self.send({"op": "publish", "topic": topic, "msg": msg})

    def subscribe(self, topic: str, cb: Callback, queue_length: int = 1, **opts: Any) -> None:
        self.callbacks[topic] = cb
        self.send({"op": "subscribe", "topic": topic, "queue_length": queue_length, **opts})

    def call(self, service: str, args: dict[str, Any], id: str | None = None) -> None:
        op = {"op": "call_service", "service": service, "args": args}
        self.send({**op, "id": id} if id else op)

    def call_wait(
        self, service: str, args: dict[str, Any], timeout: float = 10.0
    ) -> dict[str, Any]:
        """Call a service and wait for its `service_response` (TimeoutError after timeout s)."""
        cid = f"{service}:{time.monotonic_ns()}"
        self.call(service, args, cid)
        t_end = time.monotonic() + timeout
        while time.monotonic() < t_end:
            for r in list(self.responses):
                if r.get("id") == cid:
                    return r
            time.sleep(0.01)
        raise TimeoutError(f"no answer from {service} within {timeout:g} s")

    def close(self) -> None:
        self.ws.close()
        self._rx.join(timeout=2)

    def __enter__(self) -> Connection:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
