"""A blocking WebSocket client whose socket I/O all runs on one thread.

`websockets.sync.client` reads its socket on a background thread while the caller writes on its
own. Over `wss://` that is one OpenSSL connection used by two threads at once, which OpenSSL does
not allow: on a busy machine about one `wss://` connect in a hundred loses its HTTP upgrade request
to a TLS 1.3 session ticket read at the same moment and times out (the hub never sees it), and the
same race can drop frames later. So this facade drives `websockets.asyncio.client` on a private
event loop: every read and write of the TLS connection happens on that loop's thread, and callers
on any thread get the sync client's calls (`send`, `recv(timeout=)`, iteration, `close`).
"""

from __future__ import annotations

import asyncio
import contextlib
import threading
from collections.abc import Iterator
from concurrent.futures import TimeoutError as FutureTimeout
from typing import Any

from websockets.asyncio.client import ClientConnection
from websockets.asyncio.client import connect as _connect
from websockets.exceptions import ConnectionClosed


async def _open(url: str, kw: dict[str, Any]) -> ClientConnection:
    return await _connect(url, **kw)


class BlockingWebSocket:
    """One client connection; `BlockingWebSocket(url, **kw)` takes `websockets.asyncio.client.
    connect`'s keywords (`ssl`, `subprotocols`, `open_timeout`, `max_size`, ...) and raises what
    it raises (`InvalidStatus` for an HTTP refusal, `ssl.SSLError`, `OSError`, `TimeoutError`)."""

    def __init__(self, url: str, **kw: Any) -> None:
        self._loop = asyncio.new_event_loop()
        self._thread = threading.Thread(
            target=self._loop.run_forever, daemon=True, name="xrdt-ws-loop"
        )
        self._thread.start()
        try:
            self._ws: ClientConnection = self._run(_open(url, kw))
        except BaseException:
            self._stop_loop()
            raise

    def _run(self, coro: Any, timeout: float | None = None) -> Any:
        fut = asyncio.run_coroutine_threadsafe(coro, self._loop)
        try:
            return fut.result(timeout)
        except FutureTimeout:
            fut.cancel()
            raise TimeoutError(f"no message within {timeout:g} s") from None

    def _stop_loop(self) -> None:
        if self._loop.is_running():
            self._loop.call_soon_threadsafe(self._loop.stop)
        self._thread.join(timeout=5)
        if not self._thread.is_alive():
            self._loop.close()

    @property
    def close_code(self) -> int | None:
        return self._ws.close_code

    @property
    def close_reason(self) -> str | None:
        return self._ws.close_reason

    @property
    def subprotocol(self) -> str | None:
        return self._ws.subprotocol

    @property
    def remote_address(self) -> Any:
        return self._ws.remote_address

    def send(self, message: str | bytes) -> None:
        """Send one text (str) or binary (bytes) frame; ConnectionClosed once closed."""
        self._run(self._ws.send(message))

    def recv(self, timeout: float | None = None) -> str | bytes:
        """The next message; TimeoutError after `timeout` s, ConnectionClosed once closed."""
        return self._run(self._ws.recv(), timeout)

    def __iter__(self) -> Iterator[str | bytes]:
        """Messages until the connection closes (normally or not)."""
        while True:
            try:
                yield self.recv()
            except ConnectionClosed:
                return

    def close(self, code: int = 1000, reason: str = "") -> None:
        """Close the connection (waits for the closing handshake, bounded by its
        `close_timeout`) and stop the loop thread; safe to call twice."""
        if self._loop.is_closed():
            return
        with contextlib.suppress(Exception):
            self._run(self._ws.close(code, reason))
        self._stop_loop()

    def __enter__(self) -> BlockingWebSocket:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def connect(url: str, **kw: Any) -> BlockingWebSocket:
    """`with connect(url, ssl=ctx) as ws: ws.send(...); ws.recv(timeout=1)`."""
    return BlockingWebSocket(url, **kw)
