"""The Foxglove view's front door: a WebSocket server on the view's port that admits a client
as the hub's own port does (a token as `?token=` or `Authorization: Bearer`, or an insecure-local
loopback client), serves `wss://` when the hub has TLS, accepts both of Foxglove's subprotocols
(`foxglove.sdk.v1` and the classic `foxglove.websocket.v1`, which the app and older clients
offer), and relays frames both ways to the foxglove-sdk server (twin/foxglove_view.py) on a
loopback port.

Why a relay: foxglove-sdk (0.30) has no hook to refuse a client by its URL, and it answers HTTP
400 to a client that offers only the classic subprotocol; both message sets are the same
ws-protocol, so frames pass unchanged.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
from collections.abc import Callable
from http import HTTPStatus
from typing import Any

from websockets.asyncio.client import connect
from websockets.asyncio.server import Server, ServerConnection, serve
from websockets.datastructures import Headers
from websockets.exceptions import ConnectionClosed
from websockets.http11 import Request, Response

log = logging.getLogger("xrdt.foxglove")

SUBPROTOCOLS = ("foxglove.sdk.v1", "foxglove.websocket.v1")
UPSTREAM = "foxglove.sdk.v1"  # what foxglove-sdk's server speaks


class FoxgloveGate:
    """`await start()`, then `await stop()`; `port` is the bound port.

    refusal(conn, request): None to admit the client, else why not (401 with that text)."""

    def __init__(
        self,
        host: str,
        port: int,
        upstream_port: int,
        ssl: Any,
        refusal: Callable[[ServerConnection, Request], str | None],
    ) -> None:
        self.host, self.port, self.upstream = host, port, upstream_port
        self.ssl, self.refusal = ssl, refusal
        self.server: Server | None = None
        self.refused = 0
        self.clients = 0

    @property
    def url(self) -> str:
        return f"{'wss' if self.ssl else 'ws'}://{self.host}:{self.port}"

    async def start(self) -> None:
        try:
            self.server = await serve(
                self._relay,
                self.host,
                self.port,
                ssl=self.ssl,
                subprotocols=list(SUBPROTOCOLS),  # type: ignore[arg-type]
                select_subprotocol=_select,
                process_request=self._check,
                compression=None,
                max_size=None,  # the viewer's own subscribe/unsubscribe ops; bounded upstream
                close_timeout=1.0,
            )
        except OSError as exc:
            raise ValueError(
                f"cannot serve Foxglove on {self.host}:{self.port}: {exc.strerror or exc}"
            ) from exc
        if self.server.sockets:
            self.port = self.server.sockets[0].getsockname()[1]

    async def stop(self) -> None:
        if self.server is not None:
            self.server.close()
            await self.server.wait_closed()

    def _check(self, conn: ServerConnection, request: Request) -> Response | None:
        why = self.refusal(conn, request)
        if why is None:
            offered = request.headers.get("Sec-WebSocket-Protocol", "")
            if not any(p.strip() in SUBPROTOCOLS for p in offered.split(",")):
                self.refused += 1
                return _text(
                    HTTPStatus.BAD_REQUEST,
                    f"xrdt Foxglove view: offer the subprotocol {' or '.join(SUBPROTOCOLS)}",
                )
            return None
        self.refused += 1
        return _text(HTTPStatus.UNAUTHORIZED, f"xrdt Foxglove view: {why}")

    async def _relay(self, ws: ServerConnection) -> None:
        self.clients += 1
        try:
            async with connect(
                f"ws://127.0.0.1:{self.upstream}",
                subprotocols=[UPSTREAM],  # type: ignore[list-item]
                compression=None,
                max_size=None,
                open_timeout=5,
                close_timeout=1.0,
            ) as up:

                async def pipe(src: Any, dst: Any) -> None:
                    with contextlib.suppress(ConnectionClosed):
                        async for frame in src:
                            await dst.send(frame)

                tasks = [asyncio.create_task(pipe(up, ws)), asyncio.create_task(pipe(ws, up))]
                _, pending = await asyncio.wait(tasks, return_when=asyncio.FIRST_COMPLETED)
                for t in pending:
                    t.cancel()
                    with contextlib.suppress(asyncio.CancelledError, Exception):
                        await t
        except (OSError, TimeoutError) as exc:
            log.warning("Foxglove view: the foxglove-sdk server did not answer: %s", exc)
            with contextlib.suppress(Exception):
                await ws.close(1011, "the view's server is not available")
        finally:
            self.clients -= 1


def _select(conn: ServerConnection, offered: Any) -> Any:
    """The client's first subprotocol that is Foxglove's (the app offers both)."""
    for p in offered:
        if p in SUBPROTOCOLS:
            return p
    return None


def _text(status: HTTPStatus, text: str) -> Response:
    body = (text + "\n").encode()
    headers = Headers({"Content-Type": "text/plain", "Content-Length": str(len(body))})
    if status == HTTPStatus.UNAUTHORIZED:
        headers["WWW-Authenticate"] = "Bearer"
    return Response(status, status.phrase, headers, body)
