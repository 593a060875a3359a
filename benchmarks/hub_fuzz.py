"""Fuzz the hub under load: 10⁵ malformed or random messages over 20 concurrent connections
while a sim robot and two sim headsets drive the twin (each its own process, loopback only).

Messages: hypothesis strategies (`xrdt.twin.fuzzing`: random ops and fields, valid messages with
a leaf replaced, random text; random bytes as binary frames), a pool drawn once with a fixed seed
and sampled, a fifth of them cut short at a random byte. Each connection sends its share at a
fixed pace and reads every reply. Reported: hub crashes (the process must be alive and serving
afterwards), internal errors, replies vs the hub's per-client count of refused messages (every
bad message answered), and the tick duration p99 of a clean run beside the fuzzed one.

The connections run in a child process at `--generator-nice` (default 10): they stand for
clients on other machines, and on a two-core host a generator at the hub's priority takes the
core the tick process needs, which measures the generator's cost rather than the hub's (both
are reported in the README).

    python benchmarks/hub_fuzz.py --out out/bench_fuzz [--messages 100000] [--connections 20]
"""

from __future__ import annotations

import argparse
import asyncio
import json
import multiprocessing as mp
import os
import platform
import random
import time
from pathlib import Path
from typing import Any

import numpy as np
from rich.console import Console
from rich.table import Table
from websockets.asyncio.client import connect

from machine import cpu_name  # benchmarks/machine.py, next to this script
from xrdt.twin.clients.connection import Connection
from xrdt.twin.clients.live import TwinProcesses, hub_status
from xrdt.twin.fuzzing import binary_frames, fuzz_frames, sample
from xrdt.twin.messages import stamp_of

console = Console()


def pool(n: int, seed: int) -> list[str | bytes]:
    rng = random.Random(seed)
    texts = sample(fuzz_frames(), 5000, seed)
    blobs = sample(binary_frames(), 1000, seed + 1)
    base: list[str | bytes] = [*texts, *blobs]
    out: list[str | bytes] = []
    for _ in range(n):
        x = rng.choice(base)
        if rng.random() < 0.2 and len(x) > 1:
            x = x[: rng.randrange(1, len(x))]
        out.append(x)
    return out


END = json.dumps({"op": "fuzz-end"})  # refused with "unknown op 'fuzz-end'": the last reply


async def fuzz_connection(url: str, frames: list[str | bytes], rate: float) -> dict[str, Any]:
    """Send `frames` at `rate` per second, count the status replies until the end marker's."""
    replies = 0
    async with connect(url, max_size=None) as ws:
        # status ops (the replies counted) come to clients that ask for them
        await ws.send(json.dumps({"op": "set_level", "level": "error"}))
        finished = asyncio.Event()

        async def reader() -> None:
            nonlocal replies
            async for raw in ws:
                if isinstance(raw, str) and raw.startswith('{"op":"status"'):
                    if "fuzz-end" in raw:
                        finished.set()
                        return
                    replies += 1

        task = asyncio.create_task(reader())
        t0 = time.monotonic()
        for i, f in enumerate(frames):
            await ws.send(f)
            lag = t0 + (i + 1) / rate - time.monotonic()
            if lag > 0:
                await asyncio.sleep(lag)
        await ws.send(END)
        try:
            await asyncio.wait_for(finished.wait(), 60)
        finally:
            task.cancel()
    return {"sent": len(frames), "replies": replies, "complete": finished.is_set()}


def generate(url: str, share: list[list[str | bytes]], rate: float) -> list[dict[str, Any]]:
    """Every connection's frames at once (in the generator process)."""

    async def all_conns() -> list[dict[str, Any]]:
        return await asyncio.gather(*[fuzz_connection(url, f, rate) for f in share])

    return asyncio.run(all_conns())


def tick_stats(states: list[dict[str, Any]], t0: float, t1: float) -> dict[str, float]:
    ms = np.array([s["tick_ms"] for s in states if t0 <= stamp_of(s) <= t1])
    return {"ticks": int(ms.size), "tick_p50_ms": float(np.percentile(ms, 50)),
            "tick_p99_ms": float(np.percentile(ms, 99))}  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("out/bench_fuzz"))
    ap.add_argument("--messages", type=int, default=100_000)
    ap.add_argument("--connections", type=int, default=20)
    ap.add_argument("--rate", type=float, default=250.0, help="messages/s per connection")
    ap.add_argument("--clean", type=float, default=20.0, help="seconds of the clean run")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument(
        "--generator-nice", type=int, default=10, help="niceness of the fuzzing clients"
    )
    a = ap.parse_args()
    a.out.mkdir(parents=True, exist_ok=True)
    console.print(f"drawing {a.messages} messages from the hypothesis strategies …")
    frames = pool(a.messages, a.seed)
    with TwinProcesses(a.out, {"scenario": "corridor", "peds": 2}, [], ["--people", "2"]) as tw:
        states: list[dict[str, Any]] = []
        op = Connection(tw.url)
        op.subscribe("/xrdt/state", states.append, queue_length=1000)
        op.advertise("/xrdt/goal", "geometry_msgs/msg/PoseStamped")
        while not states or len(states[-1]["people"]) < 2:
            tw.check()
            time.sleep(0.1)
        op.publish("/xrdt/goal", {"pose": {"position": {"x": 16.0, "y": 0.0, "z": 0.0}}})
        time.sleep(1.0)
        t0 = time.time()
        time.sleep(a.clean)
        t1 = time.time()
        clean = tick_stats(states, t0, t1)
        s0 = hub_status(tw.port)
        share = [frames[i :: a.connections] for i in range(a.connections)]

        t2 = time.time()
        ctx = mp.get_context("spawn")
        with ctx.Pool(1, initializer=os.nice, initargs=(a.generator_nice,)) as gen:
            results = gen.apply(generate, (tw.url, share, a.rate))
        t3 = time.time()
        fuzzed = tick_stats(states, t2, t3)
        s1 = hub_status(tw.port)
        time.sleep(1.0)
        alive = tw.procs["hub"].poll() is None
        ticking = alive and hub_status(tw.port)["ticks"] > s1["ticks"]
        op.close()
    sent = sum(r["sent"] for r in results)
    replies = sum(r["replies"] for r in results)
    refused = s1["bad_messages"] - s0["bad_messages"] - len(results)  # less the end markers
    row = {
        "messages": sent, "connections": a.connections, "rate_per_connection": a.rate,
        "fuzz_s": t3 - t2, "generator_nice": a.generator_nice,
        "hub_alive": alive, "hub_ticking_after": ticking,
        "hub_crashes": int(not alive), "connections_complete": sum(r["complete"] for r in results),
        "internal_errors": s1["internal_errors"], "refused_by_hub": refused,
        "status_replies": replies, "unanswered": refused - replies,
        "clean": clean, "fuzzed": fuzzed,
        "tick_p99_ratio": fuzzed["tick_p99_ms"] / clean["tick_p99_ms"],
        "deadline_misses_during_fuzz": s1["deadline_misses"] - s0["deadline_misses"],
    }  # fmt: skip
    table = Table(
        title=f"hub fuzz — {sent} messages over {a.connections} connections — {cpu_name()}"
    )
    for head in ("hub crashes", "internal errors", "refused", "answered", "tick p99 clean (ms)",
                 "tick p99 fuzzed (ms)", "ratio"):  # fmt: skip
        table.add_column(head, justify="right")
    table.add_row(str(row["hub_crashes"]), str(row["internal_errors"]), str(refused), str(replies),
                  f"{clean['tick_p99_ms']:.1f}", f"{fuzzed['tick_p99_ms']:.1f}",
                  f"{row['tick_p99_ratio']:.2f}")  # fmt: skip
    console.print(table)
    meta = {"cpu": cpu_name(), "cores": os.cpu_count(), "python": platform.python_version()}
    (a.out / "fuzz.json").write_text(json.dumps({"meta": meta, "result": row}, indent=1))
    console.print(f"wrote {a.out / 'fuzz.json'}")


if __name__ == "__main__":
    main()
