"""The twin hub under load: hub + sim robot + 8 sim headsets at 10 Hz on loopback, each its own
process, HA-MPPI K = 1024 with the Kalman predictor (and with an ATLAS run when given).

Measured from two viewer clients (asyncio websockets clients on one thread, each frame stamped
on arrival) subscribed to /xrdt/overlays and /xrdt/state, on the same host clock as the hub:
* processing latency: tick start (the overlays' header stamp) → overlays received, the later
  of the two viewers, p50 / p99;
* frame age: the newest headset pose a tick used (its sender stamp), at delivery of that tick's
  state, for the person whose frame is oldest, p50 / p99;
* tick duration (the hub's compute time of a tick) p50 / p99, deadline misses, holds, the
  hub's CPU, its tick process included (user + system time over wall time; 100% = one core),
  and the CPU of the sim robot and headset processes, which share the machine's cores.
The robot drives between its start and goal for the whole run (a new goal when it arrives).
`--busy N` runs N CPU-bound processes beside it for the whole run (a robot computer that does
more than plan); `--anytime on off` gives a row with and one without the anytime tick
(twin/anytime.py: fewer samples when the tick's budget is short), with the samples planned per
tick (p50 and the fewest).

    python benchmarks/hub.py --out out/bench_hub [--duration 60] [--atlas-run RUN] [--busy 2]
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import platform
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
from rich.console import Console
from rich.table import Table

from machine import cpu_name, cpu_seconds  # benchmarks/machine.py, next to this script
from xrdt.twin import messages as m
from xrdt.twin.clients.live import TwinProcesses, hub_status

console = Console()
SCENARIO = str(Path(__file__).parent / "scenarios" / "hub_hall.yaml")
TARGETS = {"processing_p99_ms": 50.0, "frame_age_p99_ms": 150.0, "deadline_misses": 0}


class Viewers:
    """Two viewers on one asyncio loop in a thread, each frame stamped as it arrives (before
    it is parsed): viewer 0 subscribes /xrdt/overlays and /xrdt/state, viewer 1 /xrdt/overlays
    and publishes goals. (Threaded clients, one receiver thread each, added their GIL hand-offs,
    up to the 5 ms switch interval, to what they measured.)"""

    def __init__(self, url: str) -> None:
        self.overlays: list[list[tuple[str, float]]] = [[], []]  # per viewer: (frame, received)
        self.states: list[tuple[float, dict[str, Any]]] = []
        self.loop = asyncio.new_event_loop()
        self.thread = threading.Thread(target=self.loop.run_forever, daemon=True)
        self.thread.start()
        self.ws: dict[int, Any] = {}
        self.tasks = [asyncio.run_coroutine_threadsafe(self._view(i, url), self.loop)
                      for i in range(2)]  # fmt: skip
        t_end = time.monotonic() + 30
        while len(self.ws) < 2:
            if time.monotonic() > t_end:
                raise RuntimeError("the viewers did not connect within 30 s")
            time.sleep(0.05)

    async def _view(self, i: int, url: str) -> None:
        from websockets.asyncio.client import connect

        async with connect(url, max_size=None) as ws:
            sub = {"op": "subscribe", "type": "xrdt_msgs/msg/OverlayArray", "queue_length": 100}
            await ws.send(json.dumps({**sub, "topic": "/xrdt/overlays"}))
            if i == 0:
                await ws.send(json.dumps({"op": "subscribe", "topic": "/xrdt/state",
                                          "queue_length": 100}))  # fmt: skip
            else:
                await ws.send(json.dumps({"op": "advertise", "topic": "/xrdt/goal",
                                          "type": "geometry_msgs/msg/PoseStamped"}))  # fmt: skip
            self.ws[i] = ws
            async for raw in ws:
                t = time.time()
                if '"/xrdt/overlays"' in raw[:200]:
                    self.overlays[i].append((raw, t))
                elif '"/xrdt/state"' in raw[:200]:
                    self.states.append((t, json.loads(raw)["msg"]))

    def publish(self, topic: str, msg: dict[str, Any]) -> None:
        ws = self.ws[1]  # the viewer that advertised /xrdt/goal
        frame = json.dumps({"op": "publish", "topic": topic, "msg": msg})
        asyncio.run_coroutine_threadsafe(ws.send(frame), self.loop).result(5)

    def close(self) -> None:
        for ws in self.ws.values():
            asyncio.run_coroutine_threadsafe(ws.close(), self.loop).result(5)
        for t in self.tasks:
            t.result(10)
        self.loop.call_soon_threadsafe(self.loop.stop)
        self.thread.join(5)


def run(
    label: str,
    predictor: str,
    atlas_run: str | None,
    headsets: int,
    duration: float,
    out: Path,
    client_nice: int = 0,
    threads: int = 1,
    anytime: bool = True,
) -> dict[str, Any]:
    cfg: dict[str, Any] = {"scenario": SCENARIO, "seed": 0, "peds": headsets,
                           "predictor": predictor, "samples": 1024, "threads": threads,
                           "anytime": anytime}  # fmt: skip
    if atlas_run:
        cfg["atlas_run"] = atlas_run
    heads = ["--scenario", SCENARIO, "--people", str(headsets), "--plan-aware"]
    with TwinProcesses(out, cfg, ["--scenario", SCENARIO], heads, client_nice=client_nice) as tw:
        url, port = tw.url, tw.port
        views = Viewers(url)
        overlays, states = views.overlays, views.states
        t_wait = time.monotonic()
        while not states or len(states[-1][1]["people"]) < headsets:
            if time.monotonic() - t_wait > 90:
                raise RuntimeError("the headsets did not reach the hub within 90 s")
            time.sleep(0.1)
        goals = [np.array([16.0, 0.0]), np.array([0.0, 0.0])]
        g = 0

        def send_goal() -> None:
            views.publish("/xrdt/goal", m.PoseStamped(
                pose=m.Pose(position=m.Vector3(x=float(goals[g][0]), y=float(goals[g][1])))
            ).model_dump(exclude_none=True))  # fmt: skip

        send_goal()
        time.sleep(1.0)  # the first planning ticks (a new goal) are inside the window too
        hub_pid = tw.procs["hub"].pid
        clients = [p.pid for name, p in tw.procs.items() if name != "hub"]
        c0, t0 = cpu_seconds(hub_pid), time.time()
        k0 = sum(cpu_seconds(p) for p in clients)
        s0 = hub_status(port)
        while time.time() - t0 < duration:
            time.sleep(0.1)
            r = states[-1][1]["robot"] if states else None
            if r is not None and np.hypot(r["x"] - goals[g][0], r["y"] - goals[g][1]) < 0.5:
                g = 1 - g
                send_goal()
        c1, t1 = cpu_seconds(hub_pid), time.time()
        k1 = sum(cpu_seconds(p) for p in clients)
        s1 = hub_status(port)
        views.close()
    # Per tick: the later of the two viewers.
    got = [{m.stamp_of(json.loads(raw)["msg"]): t for raw, t in o} for o in overlays]
    ticks = [t for t in got[0] if t0 <= t <= t1 and t in got[1]]
    processing = np.array([max(got[0][t], got[1][t]) - t for t in ticks]) * 1e3
    ages, at_tick, newest = [], [], []
    tick_ms, samples = [], []
    for recv, st in states:
        if t0 <= m.stamp_of(st) <= t1:
            tick_ms.append(st["tick_ms"])
            if st.get("samples"):
                samples.append(st["samples"])
            heads = [p for p in st["people"] if p["source"].startswith("headset/")]
            if heads:
                ages.append(1e3 * (recv - min(p["stamp"] for p in heads)))
                newest.append(1e3 * (recv - max(p["stamp"] for p in heads)))
                at_tick.append(1e3 * max(p["age"] for p in heads))
    ages_a, tick_a = np.array(ages), np.array(tick_ms)
    return {
        "label": label,
        "anytime": anytime,
        "samples_p50": float(np.percentile(samples, 50)) if samples else None,
        "samples_min": int(min(samples)) if samples else None,
        "client_nice": client_nice,
        "threads": threads,
        "predictor": predictor,
        "atlas_run": atlas_run,
        "headsets": headsets,
        "duration_s": t1 - t0,
        "ticks": len(ticks),
        "tick_rate_hz": len(ticks) / (t1 - t0),
        "processing_p50_ms": float(np.percentile(processing, 50)),
        "processing_p99_ms": float(np.percentile(processing, 99)),
        "frame_age_p50_ms": float(np.percentile(ages_a, 50)),
        "frame_age_p99_ms": float(np.percentile(ages_a, 99)),
        # Its parts: the oldest person's newest frame at the tick's start (the streams' phase
        # against the tick, up to a frame period, plus transit), and the newest frame of all.
        "frame_age_at_tick_p50_ms": float(np.percentile(at_tick, 50)),
        "frame_age_at_tick_p99_ms": float(np.percentile(at_tick, 99)),
        "newest_frame_age_p50_ms": float(np.percentile(newest, 50)),
        "newest_frame_age_p99_ms": float(np.percentile(newest, 99)),
        "tick_p50_ms": float(np.percentile(tick_a, 50)),
        "tick_p99_ms": float(np.percentile(tick_a, 99)),
        "deadline_misses": s1["deadline_misses"] - s0["deadline_misses"],
        "holds": s1["holds"] - s0["holds"],
        "hub_cpu_percent": 100.0 * (c1 - c0) / (t1 - t0),
        "clients_cpu_percent": 100.0 * (k1 - k0) / (t1 - t0),
        "internal_errors": s1["internal_errors"],
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("out/bench_hub"))
    ap.add_argument("--duration", type=float, default=60.0, help="measured seconds per run")
    ap.add_argument("--headsets", type=int, nargs="+", default=[8], help="one run per count")
    ap.add_argument("--atlas-run", default=None, help="an ATLAS run (d = 64) for a second row")
    ap.add_argument(
        "--clients-nice",
        type=int,
        nargs="+",
        default=[0],
        help="the sim clients' niceness, one Kalman run each (10: clients that stand for "
        "headsets and a robot on other machines)",
    )
    ap.add_argument("--threads", type=int, default=1, help="torch threads of the hub's ticks")
    ap.add_argument("--busy", type=int, default=0, help="CPU-bound processes beside the twin")
    ap.add_argument("--anytime", nargs="+", choices=["on", "off"], default=["on"],
                    help="one row per setting of the anytime tick")  # fmt: skip
    a = ap.parse_args()
    a.out.mkdir(parents=True, exist_ok=True)
    burners = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(a.busy)]
    try:
        rows = [
            run(
                f"Kalman + Σ_h, {n} headsets" + (f", clients at nice {k}" if k else "")
                + ("" if at == "on" else ", anytime off"),
                "kf", None, n, a.duration, a.out / f"kf{n}_nice{k}_{at}", k, a.threads,
                at == "on",
            )
            for at in a.anytime
            for k in a.clients_nice
            for n in a.headsets
        ]  # fmt: skip
        if a.atlas_run:
            n = a.headsets[0]
            rows.append(run(f"ATLAS, {n} headsets", "atlas", a.atlas_run, n, a.duration,
                            a.out / f"atlas{n}"))  # fmt: skip
        else:
            console.print("ATLAS row skipped: give --atlas-run RUN (a trained d = 64 run)")
    finally:
        for b in burners:
            b.kill()
            b.wait()
    cpu = cpu_name()
    table = Table(
        title=f"twin hub, {a.headsets} sim headsets + sim robot, HA-MPPI K = 1024, {a.busy} "
        f"busy processes beside — {cpu}"
    )
    cols = [
        ("predictor", "label", "{}"), ("ticks", "ticks", "{}"),
        ("processing p50/p99 (ms)", ("processing_p50_ms", "processing_p99_ms"), "{:.1f}"),
        ("frame age p50/p99 (ms)", ("frame_age_p50_ms", "frame_age_p99_ms"), "{:.1f}"),
        ("tick p50/p99 (ms)", ("tick_p50_ms", "tick_p99_ms"), "{:.1f}"),
        ("samples p50/min", ("samples_p50", "samples_min"), "{}"),
        ("deadline misses", "deadline_misses", "{}"), ("hub CPU (%)", "hub_cpu_percent", "{:.0f}"),
        ("clients CPU (%)", "clients_cpu_percent", "{:.0f}"),
    ]  # fmt: skip
    for head, _, _ in cols:
        table.add_column(head, justify="right")
    for r in rows:
        cells = []
        for _, key, f in cols:
            if isinstance(key, tuple):
                cells.append(" / ".join(f.format(r[k]) for k in key))
            else:
                cells.append(f.format(r[key]))
        table.add_row(*cells)
    console.print(table)
    kf = rows[0]
    verdict = {k: (kf[k] <= v) for k, v in TARGETS.items()}
    console.print(f"targets ({kf['label']}): {TARGETS} → {verdict}")
    meta = {"cpu": cpu, "cores": os.cpu_count(), "python": platform.python_version(),
            "busy_processes": a.busy, "targets": TARGETS, "met": verdict}  # fmt: skip
    (a.out / "hub.json").write_text(json.dumps({"meta": meta, "rows": rows}, indent=1))
    console.print(f"wrote {a.out / 'hub.json'}")
    if kf["internal_errors"]:
        sys.exit(1)


if __name__ == "__main__":
    main()
