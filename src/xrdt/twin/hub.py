"""The digital-twin hub (`xrdt serve`): one asyncio process that speaks rosbridge v2 over
WebSocket, keeps the twin state, plans at `tick_hz`, and holds the robot when its data goes stale.

* Transport: the `websockets` library (asyncio), HTTP on the same port through its
  `process_request` hook: `/health`, `/status` (clients, rates, tick timings, watchdog) and
  `/schemas` (every message type's JSON schema). `benchmarks/ws_servers.py` measured it against
  Starlette + uvicorn for this traffic; see the README.
* Inputs are validated (`twin.protocol`, `twin.messages`); a bad message gets a `status` error
  naming the problem on that connection only. Each client has a token-bucket rate limit and a
  frame size limit; nothing a client sends can stop the hub or reach another client unchecked.
* Outputs: each subscription has its own bounded queue (`queue_length`; the config's default
  when the client asks for 0) and `throttle_rate`; one sender task per client drains its queues,
  so a slow subscriber loses its own oldest messages and never delays the tick or others.
* Ticks: at tick start the state is snapshotted (recorded as an event), the `TickEngine` runs in
  its own process (`twin/worker.py`; `tick_process: false` runs it in a thread), and its
  messages are published; a tick that overruns its deadline is counted,
  logged and its command replaced by zero; the next tick starts on the schedule, never queued.
* Access (`twin.auth`): every client authenticates (an `auth` op first, or `?token=` in the
  URL) with a token bound to a role; an op outside the role gets a `status` error, is not
  applied and is counted in `/status`. `insecure_local` lets unauthenticated loopback clients
  in with every right, for development. `tls_cert`/`tls_key` serve wss:// and https://.
* Watchdog (`twin.watchdog`): checked at every tick and `check_hz` in between; a hold publishes
  zero velocity at once and on every tick until the data is fresh again.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import math
import time
from collections import deque
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from http import HTTPStatus
from pathlib import Path
from typing import Any

import numpy as np
from websockets.asyncio.server import Server, ServerConnection, serve
from websockets.datastructures import Headers
from websockets.exceptions import ConnectionClosed
from websockets.http11 import Request, Response

from xrdt.twin import auth
from xrdt.twin import messages as msgs
from xrdt.twin import protocol as proto
from xrdt.twin.anytime import SampleBudget
from xrdt.twin.config import HubConfig
from xrdt.twin.phase import shift_to, tick_phase
from xrdt.twin.record import HubEvent, HubRecorder
from xrdt.twin.state import state_for
from xrdt.twin.tick import (
    TickEngine,
    TickOutput,
    overlays_msg,
    plan_msg,
    predictions_msg,
    state_msg,
    twist,
)
from xrdt.twin.watchdog import hold_reasons, speed_limit
from xrdt.twin.worker import TickProcess

log = logging.getLogger("xrdt.hub")


@dataclass
class Outgoing:
    """A message to deliver, encoded once per (compression, fragment size)."""

    topic: str
    msg: dict[str, Any]
    seq: int
    frames: dict[tuple[str, int | None], list[str | bytes]] = field(default_factory=dict)

    def encoded(self, compression: str, fragment_size: int | None) -> list[str | bytes]:
        key = (compression, fragment_size)
        if key not in self.frames:
            self.frames[key] = proto.encode_publish(
                self.topic, self.msg, compression, fragment_size, self.seq
            )
        return self.frames[key]


@dataclass
class Subscription:
    topic: str
    queue: deque[Outgoing]
    throttle: float  # s between messages
    compression: str
    fragment_size: int | None
    last_sent: float = -math.inf
    dropped: int = 0


class Client:
    """One connection: its subscriptions and queues, advertised topics, rate limit."""

    def __init__(self, cid: str, ws: ServerConnection, cfg: HubConfig) -> None:
        self.id, self.ws = cid, ws
        self.subs: dict[str, Subscription] = {}
        self.advertised: dict[str, str] = {}
        self.control: deque[str] = deque(maxlen=1000)  # status and service responses
        self.wake = asyncio.Event()
        self.tokens, self.stamp = cfg.rate_burst, time.monotonic()
        self.reassembly = proto.Reassembly(cfg.max_message_bytes)
        self.received = self.sent = self.errors = 0
        self.connected = time.time()
        self.sender: asyncio.Task[None] | None = None
        self.ident: auth.Identity | None = None
        self.claimed: str | None = None  # the headset id this connection publishes as
        self.refused = 0
        self.token_auth = False  # authenticated with a token (an auth op or ?token=)
        # rosbridge v2's `set_level`: status ops reach a client that asked for them (roslibpy
        # has no handler for them and raises; rosbridge_suite sends none by default)
        self.status_level: str | None = None
        self.closing = False

    def allow(self, rate: float, burst: float) -> bool:
        now = time.monotonic()
        self.tokens = min(burst, self.tokens + (now - self.stamp) * rate)
        self.stamp = now
        if self.tokens < 1.0:
            return False
        self.tokens -= 1.0
        return True

    def reply(self, text: str) -> None:
        self.control.append(text)
        self.wake.set()

    def status(self, message: str, op_id: str | None = None, level: str = "error") -> None:
        """A `status` op, if the client asked for that level (`set_level`)."""
        if self.status_level is not None and STATUS_LEVELS.get(level, 0) <= STATUS_LEVELS.get(
            self.status_level, -1
        ):
            self.reply(proto.status(message, level, op_id))

    def enqueue(self, out: Outgoing) -> None:
        sub = self.subs.get(out.topic)
        if sub is None:
            return
        if len(sub.queue) == sub.queue.maxlen:
            sub.dropped += 1  # the deque drops its oldest
        sub.queue.append(out)
        self.wake.set()


class Hub:
    """The twin hub. `await hub.start()`, then `await hub.stop()` (or `run_hub(cfg)`)."""

    def __init__(self, cfg: HubConfig, record: str | Path | None = None) -> None:
        self.cfg = cfg
        # Access and TLS first: a bad token file or certificate is reported before the tick
        # process is started.
        self.tokens = auth.TokenStore(cfg.tokens) if cfg.tokens else None
        if self.tokens is None and not cfg.insecure_local:
            raise ValueError(
                "the hub authenticates every client: give a token file (--tokens FILE, made "
                "with `xrdt token new`) or, for development on this machine, --insecure-local"
            )
        if cfg.insecure_local and cfg.host not in ("127.0.0.1", "localhost", "::1"):
            raise ValueError(
                f"--insecure-local serves loopback only, not {cfg.host}: give --tokens"
            )
        self._ssl = None
        if cfg.tls_cert or cfg.tls_key:
            from xrdt.twin.tls import server_context

            self._ssl = server_context(cfg.tls_cert, cfg.tls_key)
        from xrdt.robot import ROBOTS
        from xrdt.sim.scenario import load_scenario
        from xrdt.twin.strategies import by_name, load_strategies

        # The scenario's world: what the planner avoids, where goals may lie, and where a lost
        # person could walk.
        self.world = load_scenario(cfg.scenario).sample(cfg.seed, cfg.peds).world
        self.state = state_for(cfg, self.world)

        self.strategies = load_strategies(cfg.strategies)
        if cfg.strategy is not None:
            by_name(self.strategies, cfg.strategy)  # a clear error before anything starts
        self.state.strategy = cfg.strategy
        self.whatif_result: Any = None  # the latest twin.whatif.WhatIfResult
        self.whatifs = 0
        self._whatif_task: asyncio.Task[Any] | None = None
        self._whatif_pool = ThreadPoolExecutor(1, thread_name_prefix="xrdt-whatif")
        self.decision_auto = False
        self._decision_current = False  # the last /xrdt/decision was from a current what-if

        mppi = cfg.mppi_config()
        self.dt = mppi.dt
        # How many samples the next tick plans with (twin/anytime.py); None: always K.
        self.budget = (
            SampleBudget(mppi.num_samples, max(1, mppi.num_samples // 4),
                         cfg.plan_budget * 1e3 * cfg.deadline)
            if cfg.anytime
            else None
        )  # fmt: skip
        self.radius = ROBOTS.get(cfg.robot).radius
        # The tick process builds its planner while the hub already listens (`/health` says
        # `ready: false` and the robot is held until it has planned once).
        self.engine: TickEngine | TickProcess = (
            TickProcess(cfg, wait=False) if cfg.tick_process else TickEngine(cfg)
        )
        self.engine_ready = not cfg.tick_process
        self.engine_error: str | None = None
        self.failed: asyncio.Event | None = None  # set when the tick process cannot start
        self._record = record
        self.recorder: HubRecorder | None = None  # opened once the port is bound
        self.clients: dict[str, Client] = {}
        self._next_client = 0
        self._seq = 0
        self.server: Server | None = None
        self._tasks: list[asyncio.Task[None]] = []
        self._pool = ThreadPoolExecutor(1, thread_name_prefix="xrdt-tick")
        self.port = cfg.port
        # statistics for /status
        self.ticks = 0
        self.misses = 0
        self.tick_ms: deque[float] = deque(maxlen=600)
        self.reasons: list[str] = ["no odometry"]
        self.held = True
        self.holds = 0
        self.last_command = np.zeros(2)
        self.topic_counts: dict[str, int] = {}
        self.started = time.time()
        self.bad_messages = 0
        self.internal_errors = 0
        self._last_out: TickOutput | None = None
        self.refused: dict[str, int] = {}  # role → ops refused for being outside it
        self.auth_failures = 0
        self.claims: dict[str, str] = {}  # headset id → client id publishing as it
        self.foxglove: Any = None  # twin.foxglove_view.FoxgloveServer when serving one
        self.foxglove_gate: Any = None  # twin.foxglove_gate.FoxgloveGate in front of it
        self._scene: Any = None
        self.speed_cap = math.inf  # the lost people's limit on the robot's speed (m/s)
        self.slow: list[str] = []  # why the robot is capped
        self.loop_errors = 0  # ticks or watchdog checks whose twin state failed
        # rate budgets shared by all clients of a role and by every client: (tokens, stamp)
        self._budgets: dict[str, list[float]] = {}
        self.refused_connections = 0
        # per topic, the receive times of the last few seconds, per client (for /status)
        self._arrivals: dict[tuple[str, str], deque[float]] = {}

    # ---- lifecycle ----------------------------------------------------------------------
    async def start(self) -> None:
        ssl_ctx = self._ssl
        try:
            self.server = await serve(
                self._connection,
                self.cfg.host,
                self.cfg.port,
                process_request=self._http,
                max_size=4 * self.cfg.max_message_bytes,  # beyond this the socket is closed
                max_queue=64,
                compression=None,
                close_timeout=1.0,  # a client that never answers the close does not hold stop()
                ssl=ssl_ctx,
            )
        except OSError as exc:
            raise ValueError(
                f"cannot listen on {self.cfg.host}:{self.cfg.port}: {exc.strerror or exc}"
            ) from exc
        if self._record:
            self.recorder = HubRecorder(self._record, self.cfg)
        self.port = self.server.sockets[0].getsockname()[1] if self.server.sockets else 0
        if self.cfg.foxglove_port is not None or self.recorder is not None:
            from xrdt.twin.foxglove_view import FoxgloveServer, SceneBuilder

            self._scene = SceneBuilder(self.world, self.radius)
            if self.cfg.foxglove_port is not None:
                from xrdt.twin.foxglove_gate import FoxgloveGate

                try:  # on loopback, behind the gate: tokens, TLS, both subprotocols
                    self.foxglove = FoxgloveServer("127.0.0.1", 0)
                except Exception as exc:  # the sdk raises its own error types
                    raise ValueError(f"cannot start the Foxglove view's server: {exc}") from exc
                self.foxglove_gate = FoxgloveGate(
                    self.cfg.host, self.cfg.foxglove_port, self.foxglove.port, self._ssl,
                    self._http_refusal,
                )  # fmt: skip
                await self.foxglove_gate.start()
                log.info("Foxglove view on %s", self.foxglove_gate.url)
        loop = asyncio.get_running_loop()
        self.failed = asyncio.Event()
        self._tasks = [loop.create_task(self._tick_loop()), loop.create_task(self._watch_loop())]
        if not self.engine_ready:
            self._tasks.append(loop.create_task(self._engine_started()))
        if self.cfg.whatif_every is not None:
            self._tasks.append(loop.create_task(self._whatif_loop()))
        log.info("xrdt hub on %s://%s:%d", "wss" if ssl_ctx else "ws", self.cfg.host, self.port)

    async def _engine_started(self) -> None:
        assert isinstance(self.engine, TickProcess)
        t0 = time.monotonic()
        try:
            await self.engine.started()
        except Exception as exc:
            self.engine_error = str(exc)
            log.error("%s; the hub stops", exc)
            assert self.failed is not None
            self.failed.set()
            return
        self.engine_ready = True
        log.info("tick process ready after %.1f s", time.monotonic() - t0)

    @property
    def ready(self) -> bool:
        """The hub plans: its tick engine is built and has planned once (`TickEngine.warm_up`;
        an in-process engine, `tick_process: false`, is built before the hub listens)."""
        return self.engine_ready

    async def stop(self) -> None:
        for t in self._tasks:
            t.cancel()
        for t in self._tasks:
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await t
        if self.server is not None:
            self.server.close()
            await self.server.wait_closed()
        self._pool.shutdown(wait=True)
        self._whatif_pool.shutdown(wait=True, cancel_futures=True)
        if isinstance(self.engine, TickProcess):
            self.engine.close()
        if self.foxglove_gate is not None:
            await self.foxglove_gate.stop()
        if self.foxglove is not None:
            self.foxglove.close()
        if self.recorder is not None:
            self.recorder.close()

    # ---- HTTP -------------------------------------------------------------------------
    def _http(self, conn: ServerConnection, request: Request) -> Response | None:
        path = request.path.split("?", 1)[0]
        if request.headers.get("Upgrade", "").lower() == "websocket":
            if len(self.clients) >= self.cfg.max_connections:
                self.refused_connections += 1
                return Response(
                    HTTPStatus.SERVICE_UNAVAILABLE, "Service Unavailable",
                    Headers({"Content-Type": "text/plain", "Retry-After": "5"}),
                    f"xrdt hub: {self.cfg.max_connections} connections are open, the most it "
                    "takes; try again later\n".encode(),
                )  # fmt: skip
            return None
        if path == "/health":  # open: a liveness probe says nothing about the twin
            body: Any = {
                "ok": self.engine_error is None,
                "ready": self.ready,  # false until the planner has planned once
                "uptime_s": time.time() - self.started,
            }
            if self.engine_error is not None:
                body["error"] = self.engine_error
            data = json.dumps(body).encode()
            headers = Headers(
                {"Content-Type": "application/json", "Content-Length": str(len(data))}
            )
            return Response(HTTPStatus.OK, "OK", headers, data)
        if path.startswith("/assets/"):  # the web client's scripts: public code, no twin data
            return web_file(path)
        # Everything else (the twin's status, its world, its schemas, the web client's page)
        # needs a token, as the WebSocket does; a browser passes it as ?token= in the page's URL.
        why = self._http_refusal(conn, request)
        if why is not None:
            return Response(
                HTTPStatus.UNAUTHORIZED, "Unauthorized",
                Headers({"Content-Type": "text/plain", "WWW-Authenticate": "Bearer"}),
                f"xrdt hub: {path} {why}\n".encode(),
            )  # fmt: skip
        if path == "/status":
            body = self.status()
        elif path == "/schemas":
            body = msgs.json_schemas()
        elif path == "/world":
            body = self.world_json()
        else:
            return web_file(path)
        data = json.dumps(body, allow_nan=False, default=str).encode()
        headers = Headers({"Content-Type": "application/json", "Content-Length": str(len(data))})
        return Response(HTTPStatus.OK, "OK", headers, data)

    def world_json(self) -> dict[str, Any]:
        """The planner's world for viewers: obstacle polygons (m, map) and their bounds."""
        polys = [] if self.world is None else [p.tolist() for p in self.world.polygons]
        pts = np.array([v for p in polys for v in p]) if polys else np.zeros((1, 2))
        return {
            "scenario": self.cfg.scenario,
            "polygons": polys,
            "bounds": [*pts.min(0).tolist(), *pts.max(0).tolist()],
        }

    def _http_refusal(self, conn: ServerConnection, request: Request) -> str | None:
        """None if this HTTP request may read /status (any valid token, as `?token=` or
        `Authorization: Bearer`; or an insecure-local loopback client), else why not."""
        from urllib.parse import parse_qs, urlsplit

        if self.cfg.insecure_local and _is_loopback(conn.remote_address):
            return None
        token = parse_qs(urlsplit(request.path).query).get("token", [None])[0]
        bearer = request.headers.get("Authorization", "")
        if token is None and bearer.lower().startswith("bearer "):
            token = bearer[7:].strip()
        if token is None:
            return "needs a token: ?token=... or Authorization: Bearer ..."
        if self.tokens is None:
            return "needs a loopback client (this hub has no token file)"
        try:
            self.tokens.identify(token, time.time())
        except auth.AuthError as exc:
            self.auth_failures += 1
            return str(exc)
        return None

    def status(self) -> dict[str, Any]:
        ms = np.array(self.tick_ms) if self.tick_ms else np.zeros(1)
        up = max(time.time() - self.started, 1e-9)
        return {
            "uptime_s": up,
            "ready": self.ready,
            "ticks": self.ticks,
            "tick_hz": self.cfg.tick_hz,
            "deadline_ms": 1e3 * self.cfg.deadline,
            "deadline_misses": self.misses,
            "samples": None if self._last_out is None else self._last_out.samples,
            "tick_ms": {
                "p50": float(np.percentile(ms, 50)),
                "p99": float(np.percentile(ms, 99)),
                "max": float(ms.max()),
            },
            "watchdog": {"state": "hold" if self.held else "ok", "reasons": self.reasons},
            "holds": self.holds,
            "estop": self.state.estop,
            "command": [float(x) for x in self.last_command],
            "bad_messages": self.bad_messages,
            "auth": {
                "mode": "tokens" if self.tokens is not None else "insecure-local",
                "insecure_local": self.cfg.insecure_local,
                "failures": self.auth_failures,
                "refused": dict(sorted(self.refused.items())),
            },
            "internal_errors": self.internal_errors,
            "rates_hz": self.rates(),
            "messages": dict(sorted(self.topic_counts.items())),  # accepted since start
            "rate_window_s": RATE_WINDOW,
            "refused_connections": self.refused_connections,
            "loop_errors": self.loop_errors,
            "speed_limit": None if not self.slow else self.speed_cap,
            "lost": [
                {
                    "id": tid,
                    "source": v.source,
                    "unseen_s": time.time() - v.since,
                    "distance": v.distance if math.isfinite(v.distance) else None,
                }
                for tid, v in sorted(self._lost_now().items())
            ],
            "recording": None if self.recorder is None else str(self.recorder.path),
            "clients": [
                {
                    "id": c.id,
                    "remote": str(c.ws.remote_address),
                    "connected_s": time.time() - c.connected,
                    "received": c.received,
                    "sent": c.sent,
                    "errors": c.errors,
                    "role": c.ident.role if c.ident else None,
                    "token": c.ident.name if c.ident else None,
                    "refused": c.refused,
                    "rates_hz": self.rates(c.id),
                    "clock_offset_s": (
                        self.state.clocks[c.id].offset if c.id in self.state.clocks else None
                    ),
                    "advertised": sorted(c.advertised),
                    "subscriptions": {
                        t: {"queued": len(s.queue), "dropped": s.dropped}
                        for t, s in sorted(c.subs.items())
                    },
                }
                for c in self.clients.values()
            ],
        }

    def rates(self, client: str | None = None) -> dict[str, float]:
        """Messages per second per topic over the last `RATE_WINDOW` s, from connected
        clients (one client's, if named); a topic nobody sent on in the window is left out."""
        now = time.time()
        out: dict[str, float] = {}
        for (topic, cid), times in list(self._arrivals.items()):
            if cid not in self.clients:
                del self._arrivals[(topic, cid)]  # a client that left is not a rate
                continue
            if client is not None and cid != client:
                continue
            while times and now - times[0] > RATE_WINDOW:
                times.popleft()
            if times:
                out[topic] = out.get(topic, 0.0) + len(times) / RATE_WINDOW
        return dict(sorted(out.items()))

    def _lost_now(self) -> dict[int, Any]:
        try:
            return self.state.snapshot(time.time(), commit=False).lost
        except Exception:
            return {}

    # ---- connections ------------------------------------------------------------------
    async def _connection(self, ws: ServerConnection) -> None:
        cid = str(self._next_client)
        self._next_client += 1
        c = Client(cid, ws, self.cfg)
        self.clients[cid] = c
        self._event(HubEvent(kind="connect", t=time.time(), client=cid))
        c.sender = asyncio.get_running_loop().create_task(self._sender(c))
        gate: asyncio.TimerHandle | None = None
        try:
            try:
                self._authenticate_url(c, ws)
            except auth.AuthError as exc:  # a bad ?token= closes with 1008 and says why
                self.auth_failures += 1
                await self._close(c, 1008, str(exc))
                return
            if c.ident is None:
                gate = asyncio.get_running_loop().call_later(
                    self.cfg.auth_timeout, self._auth_timeout, c
                )
            async for raw in ws:
                try:
                    self._incoming(c, raw)
                except auth.AuthError as exc:
                    self.auth_failures += 1
                    c.errors += 1
                    c.status(str(exc))
                    if c.ident is None or exc.close:  # a failed auth or a second one
                        await self._close(c, 1008, str(exc))
                except Refused as exc:
                    role = c.ident.role if c.ident else "unauthenticated"
                    self.refused[role] = self.refused.get(role, 0) + 1
                    c.refused += 1
                    c.errors += 1
                    c.status(str(exc), exc.op_id)
                except proto.ProtocolError as exc:
                    self.bad_messages += 1
                    c.errors += 1
                    c.status(str(exc), exc.op_id)
                except Exception as exc:  # a bug must not take the hub down
                    self.internal_errors += 1
                    log.exception("internal error on a message of client %s", cid)
                    c.status(f"internal error: {type(exc).__name__}: {exc}")
        except ConnectionClosed:
            pass
        finally:
            if gate is not None:
                gate.cancel()
            del self.clients[cid]
            if c.claimed is not None and self.claims.get(c.claimed) == cid:
                del self.claims[c.claimed]
            if c.sender is not None:
                c.sender.cancel()
            self.state.client_left(cid)
            self._event(HubEvent(kind="disconnect", t=time.time(), client=cid))

    # ---- access -------------------------------------------------------------------------
    def _authenticate_url(self, c: Client, ws: ServerConnection) -> None:
        """`?token=` in the URL, else the insecure-local grant, else wait for an auth op."""
        from urllib.parse import parse_qs, urlsplit

        request = ws.request
        query = parse_qs(urlsplit(request.path).query) if request is not None else {}
        if "token" in query:
            self._auth(c, query["token"][0])
        elif self.cfg.insecure_local and _is_loopback(ws.remote_address):
            c.ident = auth.Identity(auth.LOCAL, "insecure-local")

    def _auth(self, c: Client, token: object) -> None:
        """One token per connection: a second auth op on a connection that authenticated with
        a token, right or wrong, is refused and the connection closed (1008), so a client can
        neither change its role nor guess tokens on an open connection."""
        if c.token_auth:
            role = c.ident.role if c.ident else "none"
            raise auth.AuthError(
                f"auth: this connection is already authenticated (role {role}); "
                "re-authentication is refused: open a new connection",
                close=True,
            )
        if self.tokens is None:
            raise auth.AuthError("auth: this hub has no token file (--insecure-local only)")
        c.ident = self.tokens.identify(token, time.time())
        c.token_auth = True
        if c.claimed is not None and c.ident.headset_id not in (None, c.claimed):
            c.claimed = None

    def _auth_timeout(self, c: Client) -> None:
        if c.ident is None and c.id in self.clients:
            self.auth_failures += 1
            msg = f"auth: no auth op within {self.cfg.auth_timeout:g} s"
            c.status(msg)
            asyncio.get_running_loop().create_task(self._close(c, 1008, msg))

    async def _close(self, c: Client, code: int, reason: str) -> None:
        await asyncio.sleep(0.05)  # let the sender deliver the status first
        with contextlib.suppress(Exception):
            await c.ws.close(code, reason[:120])

    def _check_rights(self, c: Client, op: proto.Op) -> None:
        """Refused if the op lies outside the client's role (nothing of it is applied)."""
        ident = c.ident
        if ident is None:
            raise Refused(
                f"{op.op} refused: authenticate first with "
                '{"op": "auth", "token": "..."} or ?token= in the URL',
                op.id,
            )
        if ident.expired(time.time()):
            c.ident = None
            raise auth.AuthError(f"auth: token {ident.name!r} expired")
        why: str | None = None
        if isinstance(op, proto.Advertise | proto.Publish):
            why = auth.may_publish(ident, op.topic, c.claimed, self.cfg.headset_goals)
            hid = proto.headset_id(op.topic)
            if why is None and hid is not None and ident.role == "headset":
                owner = self.claims.get(hid)
                if owner is not None and owner != c.id:
                    why = f"headset {hid} is already published by client {owner}"
                else:
                    self.claims[hid] = c.id
                    c.claimed = hid
        elif isinstance(op, proto.CallService):
            why = auth.may_call(ident, op.service)
            if why is not None:  # a caller waiting on its response gets one, as a failure
                body = {"op": "service_response", "service": op.service, "values": why}
                c.reply(proto.dumps({**body, "result": False, **({"id": op.id} if op.id else {})}))
        if why is not None:
            raise Refused(f"{op.op} refused: {why}", op.id)

    async def _sender(self, c: Client) -> None:
        """Drain the client's control replies and subscription queues, honouring throttles."""
        try:
            while True:
                await c.wake.wait()
                c.wake.clear()
                while True:
                    progressed = False
                    while c.control:
                        await c.ws.send(c.control.popleft())
                        progressed = True
                    now = time.monotonic()
                    soonest = math.inf
                    for sub in list(c.subs.values()):
                        if not sub.queue:
                            continue
                        due = sub.last_sent + sub.throttle
                        if now < due:
                            soonest = min(soonest, due)
                            continue
                        out = sub.queue.popleft()
                        try:
                            frames = out.encoded(sub.compression, sub.fragment_size)
                        except Exception:  # one message that cannot be encoded, not the client
                            self.internal_errors += 1
                            log.exception("cannot encode a message on %s", out.topic)
                            continue
                        for frame in frames:
                            await c.ws.send(frame)
                        c.sent += 1
                        sub.last_sent = time.monotonic()
                        progressed = True
                    if not progressed:
                        break
                if soonest < math.inf:
                    asyncio.get_running_loop().call_later(
                        max(0.0, soonest - time.monotonic()), c.wake.set
                    )
        except (ConnectionClosed, asyncio.CancelledError):
            pass

    def _incoming(self, c: Client, raw: str | bytes) -> None:
        c.received += 1
        if len(raw) > self.cfg.max_message_bytes:
            raise proto.ProtocolError(
                f"message of {len(raw)} bytes exceeds the limit of {self.cfg.max_message_bytes}"
            )
        if not c.allow(self.cfg.rate_limit, self.cfg.rate_burst):
            raise proto.ProtocolError(
                f"rate limit: more than {self.cfg.rate_limit:g} messages/s "
                f"(burst {self.cfg.rate_burst:g}); message dropped"
            )
        # Budgets shared by every client of a role, and by all: many connections of one
        # token (or of many) cannot add up to more than the hub takes.
        role = c.ident.role if c.ident else "unauthenticated"
        for key, rate in ((f"role {role}", self.cfg.role_rate_limit),
                          ("all clients", self.cfg.total_rate_limit)):  # fmt: skip
            if not self._spend(key, rate):
                raise proto.ProtocolError(
                    f"rate limit: {key} together send more than {rate:g} messages/s; "
                    "message dropped"
                )
        self._handle(c, proto.parse(raw), time.time())

    def _spend(self, key: str, rate: float) -> bool:
        """One message from the token bucket `key` (rate per s, a burst of one second's)."""
        now = time.monotonic()
        bucket = self._budgets.setdefault(key, [rate, now])
        bucket[0] = min(rate, bucket[0] + (now - bucket[1]) * rate)
        bucket[1] = now
        if bucket[0] < 1.0:
            return False
        bucket[0] -= 1.0
        return True

    def _handle(self, c: Client, op: proto.Op, now: float) -> None:
        if isinstance(op, proto.Auth):
            self._auth(c, op.token)
            return
        if isinstance(op, proto.SetLevel):  # before auth too: a client may ask why it fails
            if op.level not in STATUS_LEVELS:
                raise proto.ProtocolError(
                    f"set_level: level {op.level!r} is not one of {', '.join(STATUS_LEVELS)}",
                    op.id,
                )
            c.status_level = op.level
            return
        if not isinstance(op, proto.Fragment | proto.Png):
            self._check_rights(c, op)  # fragments and png are checked as the ops they carry
        elif c.ident is None:
            self._check_rights(c, op)
        if isinstance(op, proto.Publish):
            self._publish_in(c, op, now)
        elif isinstance(op, proto.Subscribe):
            self._subscribe(c, op)
        elif isinstance(op, proto.Unsubscribe):
            c.subs.pop(op.topic, None)
        elif isinstance(op, proto.Advertise):
            self._advertise(c, op)
        elif isinstance(op, proto.Unadvertise):
            c.advertised.pop(op.topic, None)
        elif isinstance(op, proto.CallService):
            self._service(c, op, now)
        elif isinstance(op, proto.Fragment):
            whole = c.reassembly.add(op)
            if whole is not None:
                inner = proto.parse(whole)
                if isinstance(inner, proto.Fragment):
                    raise proto.ProtocolError("a fragment may not carry fragments", op.id)
                self._handle(c, inner, now)
        elif isinstance(op, proto.Png):
            inner = proto.parse(proto.png_decode(op.data, self.cfg.max_message_bytes))
            if isinstance(inner, proto.Png | proto.Fragment):
                raise proto.ProtocolError("a png op may not carry png or fragment ops", op.id)
            self._handle(c, inner, now)

    def _advertise(self, c: Client, op: proto.Advertise) -> None:
        tname = msgs.normalise_type(op.type)
        if tname not in msgs.SCHEMAS:
            raise proto.ProtocolError(
                f"advertise {op.topic}: unknown message type {op.type!r}", op.id
            )
        known = proto.topic_type(op.topic)
        if known is not None:
            if known[0] != tname:
                raise proto.ProtocolError(
                    f"advertise {op.topic}: the topic carries {known[0]}, not {op.type}", op.id
                )
            if known[1] == "hub":
                raise proto.ProtocolError(f"{op.topic} is published by the hub only", op.id)
        c.advertised[op.topic] = tname

    def _publish_in(self, c: Client, op: proto.Publish, now: float) -> None:
        known = proto.topic_type(op.topic)
        tname = c.advertised.get(op.topic) or (known[0] if known else None)
        if tname is None:
            raise proto.ProtocolError(
                f"publish {op.topic}: advertise the topic with its type first", op.id
            )
        if known is not None and known[1] == "hub":
            raise proto.ProtocolError(f"{op.topic} is published by the hub only", op.id)
        try:
            msg = proto.validate_msg(tname, op.msg, f"publish {op.topic}")
        except proto.ProtocolError as exc:  # the reply names the op it answers
            raise proto.ProtocolError(str(exc), op.id) from None
        if op.topic == "/xrdt/strategy":
            from xrdt.twin.strategies import by_name

            assert isinstance(msg, msgs.StrategyChoice)
            try:
                by_name(self.strategies, msg.name)
            except ValueError as exc:
                raise proto.ProtocolError(f"publish /xrdt/strategy: {exc}", op.id) from None
        if op.topic == "/xrdt/goal":
            self._check_goal(msg, op.id)
        sent = msg.header.stamp.to_sec() if hasattr(msg, "header") else now
        if known is not None:
            try:
                self.state.ingest(op.topic, c.id, msg, now)
            except ValueError as exc:  # the twin cannot use it; ingest changed nothing
                raise proto.ProtocolError(f"publish {op.topic}: {exc}", op.id) from None
        # What goes on is the validated message written anew, never the client's bytes: a
        # CBOR value of a type JSON lacks (bytes, Decimal) once stopped every JSON subscriber.
        clean = msg.model_dump(mode="json", exclude_none=True)
        if self.recorder is not None:
            self.recorder.inbound(op.topic, tname, c.id, proto.dumps(clean).encode(), now, sent)
        self.topic_counts[op.topic] = self.topic_counts.get(op.topic, 0) + 1
        self._arrivals.setdefault((op.topic, c.id), deque(maxlen=4096)).append(now)
        self._fan_out(op.topic, clean, exclude=c)
        if op.topic == "/xrdt/strategy":
            self.decision_auto = False
            self._publish_decision(now)

    def _check_goal(self, msg: Any, op_id: str | None) -> None:
        """A goal must lie within the world's bounds (ProtocolError naming both otherwise):
        a finite but huge one made every tick fail and stopped planning until a new goal."""
        p = msg.pose.position
        x0, y0, x1, y1 = self.goal_bounds()
        if not (x0 <= p.x <= x1 and y0 <= p.y <= y1):
            raise proto.ProtocolError(
                f"publish /xrdt/goal: goal ({p.x:.6g}, {p.y:.6g}) lies outside the world's "
                f"bounds x {x0:g}..{x1:g}, y {y0:g}..{y1:g} m; refused",
                op_id,
            )

    def goal_bounds(self) -> tuple[float, float, float, float]:
        """(xmin, ymin, xmax, ymax) where goals may lie, m: the world's polygons' bounds, or
        ±`OPEN_WORLD` m in a world without any."""
        if self.world is None or not self.world.polygons:
            return (-OPEN_WORLD, -OPEN_WORLD, OPEN_WORLD, OPEN_WORLD)
        return self.world.bounds()

    def _subscribe(self, c: Client, op: proto.Subscribe) -> None:
        known = proto.topic_type(op.topic)
        if op.type and known and msgs.normalise_type(op.type) != known[0]:
            raise proto.ProtocolError(
                f"subscribe {op.topic}: the topic carries {known[0]}, not {op.type}", op.id
            )
        q = op.queue_length or self.cfg.queue_length
        old = c.subs.get(op.topic)
        c.subs[op.topic] = Subscription(
            op.topic,
            deque(old.queue if old else (), maxlen=q),
            op.throttle_rate / 1e3,
            op.compression,
            op.fragment_size,
        )

    def _service(self, c: Client, op: proto.CallService, now: float) -> None:
        answered = False

        def respond(values: Any, ok: bool) -> None:
            nonlocal answered
            answered = True
            body = {"op": "service_response", "service": op.service, "values": values, "result": ok}
            if op.id is not None:
                body["id"] = op.id
            c.reply(proto.dumps(body))

        try:
            self._serve(c, op, now, respond)
        except proto.ProtocolError as exc:
            # Wrong args: a caller waiting on its response gets one, as a failure naming why.
            if not answered:
                respond(str(exc), False)
            raise proto.ProtocolError(str(exc), op.id) from None

    def _serve(self, c: Client, op: proto.CallService, now: float, respond: Any) -> None:
        """Answer one service call with respond(values, ok); ProtocolError for wrong args."""

        if op.service == "/xrdt/whatif":
            req_w = proto.validate_msg("xrdt_msgs/srv/WhatIf_Request", op.args or {}, op.service)
            assert isinstance(req_w, msgs.WhatIfRequest)
            if self._whatif_task is not None and not self._whatif_task.done():
                respond("a what-if is running; ask again when it has answered", False)
                return
            self._whatif_task = asyncio.get_running_loop().create_task(self._whatif(req_w, respond))
            return
        if op.service == "/xrdt/clear_lost":
            req_c = proto.validate_msg("xrdt_msgs/srv/ClearLost_Request", op.args or {}, op.service)
            assert isinstance(req_c, msgs.ClearLostRequest)
            who = c.ident.name if c.ident else c.id
            try:
                cleared = self.state.clear_lost(req_c.ids, now, f"cleared by {who}")
            except ValueError as exc:
                respond({"success": False, "message": str(exc), "cleared": []}, False)
                return
            log.warning("lost people %s cleared by %s (client %s)", cleared, who, c.id)
            self._event(HubEvent(kind="clear_lost", t=now, client=c.id, name=who, ids=cleared))
            text = f"cleared {len(cleared)} lost: {cleared}" if cleared else "nobody was lost"
            respond({"success": True, "message": text, "cleared": cleared}, True)
            return
        if op.service.startswith("/rosapi/"):
            from xrdt.twin.rosapi import answer

            try:
                values = answer(op.service, op.args, self._topics_now())
            except ValueError as exc:
                respond(str(exc), False)
                raise proto.ProtocolError(str(exc), op.id) from None
            respond(values, True)
            return
        if op.service != "/xrdt/estop":
            offered = ", ".join(sorted(proto.SERVICES))
            respond(f"unknown service {op.service!r}; the hub offers {offered}", False)
            raise proto.ProtocolError(f"unknown service {op.service!r}", op.id)
        req = proto.validate_msg("std_srvs/srv/SetBool_Request", op.args or {}, op.service)
        assert isinstance(req, msgs.SetBoolRequest)
        self.state.set_estop(req.data)
        self._event(HubEvent(kind="estop", t=now, client=c.id, value=req.data))
        if req.data:
            self._hold(["estop"], now)
        respond({"success": True, "message": "holding" if req.data else "released"}, True)

    def _topics_now(self) -> dict[str, str]:
        """Every topic with a publisher now, by type: the contract's hub topics and what the
        connected clients advertised or publish (rosapi's view)."""
        out = {t: ty for t, ty, who in proto.TOPICS if who == "hub" and "<" not in t}
        for c in self.clients.values():
            out.update(c.advertised)
        for topic, _ in self._arrivals:
            known = proto.topic_type(topic)
            if known is not None:
                out.setdefault(topic, known[0])
        return dict(sorted(out.items()))

    # ---- what-if (VR-DT) and decision (MR-DT) --------------------------------------------
    async def _whatif(self, req: Any = None, respond: Any = None) -> Any:
        """Simulate every strategy from the twin now (twin/whatif.py) beside the hub's loop,
        publish the result on /xrdt/whatif, answer the call, and with `auto_strategy` make the
        best-ranked strategy the planner's."""
        from xrdt.robot import ROBOTS, Unicycle
        from xrdt.twin.decision import twin_view, whatif_msg
        from xrdt.twin.environment import world_with
        from xrdt.twin.whatif import run_whatif

        cfg = self.cfg.whatif
        if req is not None and (req.duration or req.rollouts):
            asked = {"duration": req.duration, "rollouts": req.rollouts}
            cfg = cfg.model_copy(update={k: v for k, v in asked.items() if v})
        now = time.time()
        try:
            snap = self.state.snapshot(now, commit=False)
            view = twin_view(snap, self._last_out, world_with(self.world, snap.obstacles), self.dt)
        except ValueError as exc:
            if respond is not None:
                respond(str(exc), False)
            return None
        planner_cfg = self.cfg.mppi_config()
        robot = Unicycle(ROBOTS.get(self.cfg.robot))
        try:
            res = await asyncio.get_running_loop().run_in_executor(
                self._whatif_pool,
                lambda: run_whatif(view, self.strategies, cfg, planner_cfg, self.cfg.method, robot),
            )
        except Exception as exc:  # a what-if must never take the hub down
            self.internal_errors += 1
            log.exception("what-if failed")
            if respond is not None:
                respond(f"what-if failed: {exc}", False)
            return None
        self.whatif_result = res
        self.whatifs += 1
        now = time.time()
        msg = whatif_msg(res, now)
        self.publish("/xrdt/whatif", msg, now)
        if respond is not None:
            respond(msg, True)
        if self.cfg.auto_strategy:
            self.state.strategy = res.best.strategy.name
            self.decision_auto = True
            self._event(HubEvent(kind="strategy", t=time.time(), name=res.best.strategy.name))
        if self.state.strategy is not None:
            self._publish_decision(time.time())
        return res

    async def _whatif_loop(self) -> None:
        every = self.cfg.whatif_every
        assert every is not None
        while True:
            await asyncio.sleep(every)
            snap = self.state.snapshot(time.time(), commit=False)
            if snap.robot is not None and snap.goal is not None:
                if self._whatif_task is None or self._whatif_task.done():
                    self._whatif_task = asyncio.get_running_loop().create_task(self._whatif())
                    await asyncio.wait({self._whatif_task})

    def _publish_decision(self, now: float) -> None:
        from xrdt.twin.decision import decision_msg, is_current

        name = self.state.strategy
        if name is None:
            return
        self._decision_current = is_current(self.whatif_result, now)
        self.publish("/xrdt/decision", decision_msg(self.whatif_result, name,
                                                     self.decision_auto, now), now)  # fmt: skip

    # ---- output -----------------------------------------------------------------------
    def _event(self, ev: HubEvent) -> None:
        if self.recorder is not None:
            self.recorder.event(ev)

    def _fan_out(self, topic: str, msg: dict[str, Any], exclude: Client | None = None) -> None:
        self._seq += 1
        out = Outgoing(topic, msg, self._seq)
        for c in self.clients.values():
            if c is not exclude and topic in c.subs:
                c.enqueue(out)

    def publish(self, topic: str, msg: dict[str, Any], t: float) -> None:
        """Publish a hub message (recorded) to every subscriber."""
        if self.recorder is not None:
            tname = proto.topic_type(topic)
            assert tname is not None
            self.recorder.outbound(topic, tname[0], proto.dumps(msg).encode(), t)
        self._fan_out(topic, msg)

    def _hold(self, reasons: list[str], now: float) -> None:
        """Hold the robot now: zero velocity, published at once on a change to a hold."""
        if not self.held:
            self.holds += 1
            log.warning("hold: %s", "; ".join(reasons))
            self.last_command = np.zeros(2)
            self.publish("/robot/cmd_vel", twist(np.zeros(2)), now)
        self.held = True
        self.reasons = reasons

    async def _watch_loop(self) -> None:
        period = 1.0 / self.cfg.watchdog.check_hz
        while True:
            await asyncio.sleep(period)
            now = time.time()
            reasons = self._reasons(now)
            if reasons:
                self._hold(reasons, now)
            self._close_expired(now)

    def _close_expired(self, now: float) -> None:
        """A connection whose token expired is told so and closed (1008) at once, not at its
        next op: it would otherwise keep receiving what it subscribed to."""
        for c in list(self.clients.values()):
            ident = c.ident
            if ident is not None and ident.expired(now) and not c.closing:
                c.closing = True
                self.auth_failures += 1
                msg = f"auth: token {ident.name!r} expired"
                c.status(msg)
                c.ident = None
                c.subs.clear()  # nothing more reaches it
                asyncio.get_running_loop().create_task(self._close(c, 1008, msg))

    def _reasons(self, now: float) -> list[str]:
        """The watchdog's view now, from the state without numbering a tick; a robot driving
        faster than a lost person nearby allows is held until the next tick slows it."""
        try:
            snap = self.state.snapshot(now, commit=False)
        except Exception as exc:  # a state that cannot be read is a hold, never silence
            return [self._state_failed(exc)]
        last = self._last_out
        missed = last is not None and last.compute_ms > 1e3 * self.cfg.deadline
        reasons = hold_reasons(snap, self.cfg.watchdog, missed)
        cap, why = speed_limit(snap, self.cfg.watchdog, self.radius)
        if abs(float(self.last_command[0])) > cap + 1e-9:
            reasons += [f"{w} (driving at {float(self.last_command[0]):.2f} m/s)" for w in why]
        return reasons

    def _state_failed(self, exc: BaseException) -> str:
        self.internal_errors += 1
        self.loop_errors += 1
        log.exception("the twin state failed; holding", exc_info=exc)
        return f"twin state failed: {type(exc).__name__}: {exc}"[:200]

    def _phase_shift(self, next_t: float) -> float:
        """How far to move the tick due at monotonic time next_t so that it starts just after
        the connected headsets' pose frames arrive (0: leave it; twin/phase.py)."""
        now = time.time()
        fresh = [list(a) for a in self.state.arrivals.values() if a and now - a[-1] < 1.0]
        target = tick_phase(fresh, self.cfg.period, self.cfg.align_margin)
        if target is None:
            return 0.0
        wall = now + (next_t - time.monotonic())
        return shift_to(wall, target, self.cfg.period, tolerance=0.005)

    async def _tick_loop(self) -> None:
        loop = asyncio.get_running_loop()
        period = self.cfg.period
        next_t = time.monotonic()
        realign = next_t
        while True:
            next_t += period
            if self.cfg.align_ticks and next_t >= realign:
                realign = next_t + 2.0  # re-estimated every 2 s
                next_t += self._phase_shift(next_t)
            delay = next_t - time.monotonic()
            if delay < 0:  # overran: skip the missed slots, never queue them
                next_t += math.ceil(-delay / period) * period
                delay = next_t - time.monotonic()
            await asyncio.sleep(delay)
            t = time.time()
            if not self.engine_ready:  # no tick (and none recorded) before the planner exists
                self._hold(["planner starting"], t)
                continue
            try:
                snap = self.state.snapshot(t)
            except Exception as exc:  # the loop goes on: a hold with its reason, every tick
                self._hold([self._state_failed(exc)], time.time())
                continue
            if self.budget is not None:
                snap.samples = self.budget.samples
            self._event(HubEvent(kind="tick", t=t, tick=snap.tick, samples=snap.samples or 0))
            try:
                if isinstance(self.engine, TickProcess):
                    out = await self.engine.step_async(snap)
                else:
                    out = await loop.run_in_executor(self._pool, self.engine.step, snap)
            except Exception as exc:
                self.internal_errors += 1
                self.loop_errors += 1
                log.exception("tick %d failed; holding", snap.tick)
                self._hold([f"tick {snap.tick} failed: {type(exc).__name__}: {exc}"[:200]],
                           time.time())  # fmt: skip
                continue
            self._last_out = out
            if self.budget is not None and out.samples:
                self.budget.observe(out.samples, out.compute_ms)
            try:
                await self._publish_tick(out, snap)
            except Exception as exc:
                self._hold([f"tick {snap.tick}: publishing failed: {exc}"[:200]], time.time())
                self.internal_errors += 1
                log.exception("tick %d: publishing failed; holding", snap.tick)

    async def _publish_tick(self, out: TickOutput, snap: Any) -> None:
        self.ticks += 1
        self.tick_ms.append(out.compute_ms)
        missed = out.compute_ms > 1e3 * self.cfg.deadline
        if missed:
            self.misses += 1
            log.warning(
                "tick %d missed its deadline: %.1f ms > %.0f ms",
                out.tick, out.compute_ms, 1e3 * self.cfg.deadline,
            )  # fmt: skip
        # The gate uses the state now, after planning: an estop or a stale stream that arrived
        # during the tick wins over its command.
        now = time.time()
        reasons = hold_reasons(snap, self.cfg.watchdog, missed) or self._reasons(now)
        cap, slow = speed_limit(snap, self.cfg.watchdog, self.radius)
        if reasons:
            self._hold(reasons, now)
            command = np.zeros(2)
        else:
            self.held, self.reasons = False, []
            command = out.planned.copy()
            if abs(command[0]) > cap:  # near a lost person: creep either way, turning as planned
                command[0] = math.copysign(cap, command[0])
        self.speed_cap, self.slow = cap, slow
        self.last_command = command
        dt = self.dt
        # The command first, then what the headsets draw (the latency people see) and the
        # twin's state; their senders run before the plan and predictions that viewers and
        # plan-aware clients read are built (2-3 ms with eight people).
        self.publish("/robot/cmd_vel", twist(command), now)
        overlays = overlays_msg(out, snap, self.radius, bool(reasons))
        if self.whatif_result is not None:
            from xrdt.twin.decision import decision_overlays, is_current

            overlays["overlays"] += decision_overlays(self.whatif_result, snap.strategy)
            if self._decision_current and not is_current(self.whatif_result, now):
                self._publish_decision(now)  # once, as it turns stale: shown as such
        self.publish("/xrdt/overlays", overlays, now)
        self.publish(
            "/xrdt/state",
            state_msg(
                out,
                snap,
                command,
                reasons,
                out.compute_ms,
                self.misses,
                slow,
                None if not slow else cap,
            ),
            now,
        )
        await asyncio.sleep(0)
        self.publish("/xrdt/plan", plan_msg(out, dt), now)
        self.publish("/xrdt/predictions", predictions_msg(out, dt), now)
        if self._scene is not None:
            try:
                view = self._scene.messages(out, snap, command, bool(reasons))
                if self.foxglove is not None:
                    self.foxglove.log(view, now)
                if self.recorder is not None:
                    self.recorder.view(view, now)
            except Exception:  # the view is for people looking; it must never stop the tick
                self.internal_errors += 1
                log.exception("tick %d: the Foxglove view failed", out.tick)


WEB = Path(__file__).parent / "web"  # the web client, built there by `make web` (web/)
MIME = {".html": "text/html; charset=utf-8", ".js": "text/javascript", ".css": "text/css",
        ".svg": "image/svg+xml", ".png": "image/png", ".json": "application/json",
        ".wasm": "application/wasm", ".ico": "image/x-icon"}  # fmt: skip


def web_file(path: str) -> Response:
    """A file of the built web client (GET / is its index.html), or 404 saying what is served."""
    rel = "index.html" if path in ("/", "") else path.lstrip("/")
    target = (WEB / rel).resolve()
    if WEB.resolve() in target.parents and target.is_file():
        data = target.read_bytes()
        ctype = MIME.get(target.suffix, "application/octet-stream")
        cache = "no-cache" if target.suffix == ".html" else "max-age=86400"
        headers = Headers({"Content-Type": ctype, "Content-Length": str(len(data)),
                           "Cache-Control": cache})  # fmt: skip
        return Response(HTTPStatus.OK, "OK", headers, data)
    why = "" if (WEB / "index.html").is_file() else " (the web client is not built: `make web`)"
    text = (
        "xrdt hub: WebSocket on /, HTTP on /health, /status, /schemas, /world, "
        f"the web client at /{why}\n"
    )
    return Response(
        HTTPStatus.NOT_FOUND, "Not Found", Headers({"Content-Type": "text/plain"}), text.encode()
    )


OPEN_WORLD = 1000.0  # m: where goals may lie in a world without walls
STATUS_LEVELS = {"none": -1, "error": 0, "warning": 1, "info": 2}
RATE_WINDOW = 5.0  # s: /status reports the rates of this last window


class Refused(proto.ProtocolError):
    """An op outside the client's role (or before it authenticated)."""


def _is_loopback(addr: Any) -> bool:
    import ipaddress

    try:
        host = addr[0] if isinstance(addr, tuple) else str(addr)
        return ipaddress.ip_address(host).is_loopback
    except (ValueError, TypeError, IndexError):
        return False


async def run_hub(
    cfg: HubConfig,
    record: str | Path | None = None,
    duration: float | None = None,
    ready: Any = None,
) -> Hub:
    """Serve until cancelled (Ctrl-C, SIGTERM) or for `duration` s; `ready(hub)` is called once
    it listens. The recording is closed cleanly on the way out."""
    import signal

    hub = Hub(cfg, record)
    try:
        await hub.start()
    except BaseException:
        await hub.stop()  # the tick process and anything started before the failure
        raise
    if ready is not None:
        ready(hub)
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM):
        with contextlib.suppress(NotImplementedError, RuntimeError):
            loop.add_signal_handler(sig, stop.set)
    assert hub.failed is not None
    waits = [loop.create_task(stop.wait()), loop.create_task(hub.failed.wait())]
    try:
        await asyncio.wait(waits, timeout=duration, return_when=asyncio.FIRST_COMPLETED)
    finally:
        for w in waits:
            w.cancel()
        await hub.stop()
    if hub.engine_error is not None:
        raise ValueError(f"the hub could not plan: {hub.engine_error}")
    return hub


class HubThread:
    """A hub on its own event loop in a background thread, for tests and notebooks:

    with HubThread(HubConfig(port=0, insecure_local=True)) as h:
        url = f"ws://127.0.0.1:{h.port}"   # h.hub is the Hub; h.call(fn) runs fn on its loop
    """

    def __init__(self, cfg: HubConfig, record: str | Path | None = None) -> None:
        import threading

        self.cfg, self.record = cfg, record
        self.hub: Hub | None = None
        self._ready = threading.Event()
        self._error: BaseException | None = None
        self._loop = asyncio.new_event_loop()
        self._stop: asyncio.Event | None = None
        self._thread = threading.Thread(target=self._run, daemon=True, name="xrdt-hub")

    def _run(self) -> None:
        async def main() -> None:
            self._stop = asyncio.Event()
            try:
                self.hub = Hub(self.cfg, self.record)
                await self.hub.start()
                # Entered once the planner exists, as a hub that is ready to plan.
                assert self.hub.failed is not None
                while not self.hub.engine_ready:
                    if self.hub.failed.is_set():
                        raise ValueError(f"the hub could not plan: {self.hub.engine_error}")
                    await asyncio.sleep(0.02)
            except BaseException as exc:
                if self.hub is not None:
                    await self.hub.stop()
                self._error = exc
                self._ready.set()
                return
            self._ready.set()
            await self._stop.wait()
            await self.hub.stop()

        self._loop.run_until_complete(main())
        self._loop.close()

    @property
    def port(self) -> int:
        assert self.hub is not None
        return self.hub.port

    def __enter__(self) -> HubThread:
        self._thread.start()
        if not self._ready.wait(timeout=300):
            raise RuntimeError("the hub thread did not start within 300 s")
        if self._error is not None:
            raise self._error
        return self

    def __exit__(self, *exc: object) -> None:
        if self._stop is not None:
            self._loop.call_soon_threadsafe(self._stop.set)
        self._thread.join(timeout=30)

    def call(self, fn: Any) -> Any:
        """Run fn() on the hub's loop and return its result (thread-safe access to the hub)."""
        import concurrent.futures

        fut: concurrent.futures.Future[Any] = concurrent.futures.Future()

        def go() -> None:
            try:
                fut.set_result(fn())
            except BaseException as exc:
                fut.set_exception(exc)

        self._loop.call_soon_threadsafe(go)
        return fut.result(timeout=10)
