"""Which WebSocket server library the hub uses: `websockets` (asyncio) against Starlette on
uvicorn, on the hub's own traffic shape, both on loopback in a child process.

Each server answers every text message with a rosbridge-like JSON reply of the same size
(parse + dump, as the hub does) and serves one HTTP route. Clients (websockets' asyncio client,
the same for both) measure: round-trip latency of 1 kB messages, one at a time, p50 / p99;
throughput with 20 connections sending as fast as they get replies (messages/s); and the HTTP
GET round trip. The server process's CPU per message is reported too.

    pip install -e ".[bench]"         # starlette + uvicorn, only for this benchmark
    python benchmarks/ws_servers.py --out out/bench_ws
"""

from __future__ import annotations

import argparse
import asyncio
import json
import multiprocessing as mp
import os
import platform
import time
import urllib.request
from pathlib import Path
from typing import Any

import numpy as np
from rich.console import Console
from rich.table import Table

from machine import cpu_name, cpu_seconds  # benchmarks/machine.py, next to this script
from xrdt.twin.clients.live import free_port

console = Console()


def reply(text: str) -> str:
    msg = json.loads(text)
    return json.dumps({"op": "publish", "topic": "/echo", "msg": msg}, separators=(",", ":"))


def serve_websockets(port: int) -> None:
    from http import HTTPStatus

    from websockets.asyncio.server import serve
    from websockets.datastructures import Headers
    from websockets.http11 import Response

    async def handler(ws: Any) -> None:
        async for m in ws:
            await ws.send(reply(m))

    def http(conn: Any, req: Any) -> Any:
        if req.path == "/health":
            body = b'{"ok": true}'
            return Response(HTTPStatus.OK, "OK", Headers({"Content-Type": "application/json",
                            "Content-Length": str(len(body))}), body)  # fmt: skip
        return None

    async def main() -> None:
        async with serve(handler, "127.0.0.1", port, process_request=http, compression=None):
            await asyncio.Future()

    asyncio.run(main())


def serve_starlette(port: int) -> None:
    import uvicorn
    from starlette.applications import Starlette
    from starlette.responses import JSONResponse
    from starlette.routing import Route, WebSocketRoute
    from starlette.websockets import WebSocket, WebSocketDisconnect

    async def ws_endpoint(ws: WebSocket) -> None:
        await ws.accept()
        try:
            while True:
                await ws.send_text(reply(await ws.receive_text()))
        except WebSocketDisconnect:
            pass

    async def health(request: Any) -> JSONResponse:
        return JSONResponse({"ok": True})

    app = Starlette(routes=[Route("/health", health), WebSocketRoute("/", ws_endpoint)])
    uvicorn.run(app, host="127.0.0.1", port=port, log_level="error", ws_per_message_deflate=False)


SERVERS = {"websockets": serve_websockets, "starlette+uvicorn": serve_starlette}


async def measure(port: int, n_rtt: int, seconds: float, conns: int) -> dict[str, float]:
    from websockets.asyncio.client import connect

    url = f"ws://127.0.0.1:{port}/"
    payload = json.dumps({"data": "x" * 1000})
    rtt = []
    async with connect(url, compression=None) as ws:
        for _ in range(50):  # warm-up
            await ws.send(payload)
            await ws.recv()
        for _ in range(n_rtt):
            t = time.perf_counter()
            await ws.send(payload)
            await ws.recv()
            rtt.append(1e3 * (time.perf_counter() - t))
    count = 0

    async def pump() -> None:
        nonlocal count
        async with connect(url, compression=None) as ws:
            t_end = time.perf_counter() + seconds
            while time.perf_counter() < t_end:
                await ws.send(payload)
                await ws.recv()
                count += 1

    await asyncio.gather(*[pump() for _ in range(conns)])
    http = []
    for _ in range(200):
        t = time.perf_counter()
        urllib.request.urlopen(f"http://127.0.0.1:{port}/health").read()
        http.append(1e3 * (time.perf_counter() - t))
    return {
        "rtt_p50_ms": float(np.percentile(rtt, 50)),
        "rtt_p99_ms": float(np.percentile(rtt, 99)),
        "throughput_msgs_s": count / seconds,
        "http_p50_ms": float(np.percentile(http, 50)),
        "messages": n_rtt + 50 + count,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("out/bench_ws"))
    ap.add_argument("--rtt", type=int, default=2000)
    ap.add_argument("--seconds", type=float, default=5.0)
    ap.add_argument("--connections", type=int, default=20)
    ap.add_argument("--rounds", type=int, default=2, help="alternating rounds per server")
    a = ap.parse_args()
    a.out.mkdir(parents=True, exist_ok=True)
    results: dict[str, list[dict[str, float]]] = {k: [] for k in SERVERS}
    for _ in range(a.rounds):  # interleaved, so drift of the machine hits both
        for name, target in SERVERS.items():
            port = free_port()
            proc = mp.get_context("spawn").Process(target=target, args=(port,), daemon=True)
            proc.start()
            for _ in range(100):
                try:
                    urllib.request.urlopen(f"http://127.0.0.1:{port}/health", timeout=1)
                    break
                except OSError:
                    time.sleep(0.1)
            c0 = cpu_seconds(proc.pid)
            r = asyncio.run(measure(port, a.rtt, a.seconds, a.connections))
            r["server_cpu_us_per_msg"] = 1e6 * (cpu_seconds(proc.pid) - c0) / r["messages"]
            proc.terminate()
            proc.join(5)
            results[name].append(r)
    table = Table(title=f"WebSocket servers, 1 kB JSON messages, loopback — {cpu_name()}")
    for head in ("server", "round trip p50 / p99 (ms)", f"throughput, {a.connections} conns "
                 "(msg/s)", "server CPU per msg (µs)", "HTTP GET p50 (ms)"):  # fmt: skip
        table.add_column(head, justify="right")
    summary = {}
    for name, rs in results.items():
        med = {k: float(np.median([r[k] for r in rs])) for k in rs[0]}
        summary[name] = med
        table.add_row(name, f"{med['rtt_p50_ms']:.3f} / {med['rtt_p99_ms']:.3f}",
                      f"{med['throughput_msgs_s']:.0f}", f"{med['server_cpu_us_per_msg']:.0f}",
                      f"{med['http_p50_ms']:.2f}")  # fmt: skip
    console.print(table)
    meta = {"cpu": cpu_name(), "cores": os.cpu_count(), "python": platform.python_version()}
    (a.out / "ws_servers.json").write_text(
        json.dumps({"meta": meta, "summary": summary, "rounds": results}, indent=1)
    )
    console.print(f"wrote {a.out / 'ws_servers.json'}")


if __name__ == "__main__":
    main()
