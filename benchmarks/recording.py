"""Recording benchmark: what closing a chunk every second costs, and what a SIGKILL loses.

Part 1 writes the same 10 minutes of a headset's streams (pose at 30 Hz, gaze at 30 Hz,
keypoints at 10 Hz: 70 messages/s of data time) with two chunk policies: 64 KiB chunks only, and
64 KiB chunks closed at least every second of data (the writer's default flush_interval = 1 s is
wall-clock time; here the flush is triggered by data time, which at real-time rates is the same
policy). It reports file size, write time per message and chunk count.

Part 2 runs real writers at 30 messages/s in subprocesses, kills each with SIGKILL at a
different phase of the flush timer, reads the file back and reports how much data was lost
(last message written − last message read), with the default flush interval and without one.

    python benchmarks/recording.py --out out/bench_recording
"""

from __future__ import annotations

import argparse
import json
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from rich.console import Console
from rich.table import Table

from machine import cpu_name  # benchmarks/machine.py, next to this script
from xrdt.data.recording import SessionWriter, read_session
from xrdt.data.schema import EyeGaze, HeadsetPose, Keypoints2D, PersonKeypoints, SessionMetadata

console = Console()
META = SessionMetadata(session_id="bench")


def _messages(seconds: float) -> list[tuple[str, object]]:
    out: list[tuple[str, object]] = []
    for k in range(int(seconds * 30)):
        t = k / 30
        out.append(
            (
                "/headset/pose",
                HeadsetPose(
                    stamp=t, receive_stamp=t, x=0.4 * t, y=0.1, z=1.7, yaw=0.01 * k, pitch=0, roll=0
                ),
            )
        )
        out.append(("/headset/gaze", EyeGaze(stamp=t, receive_stamp=t, u=320 + k % 7, v=240)))
        if k % 3 == 0:
            person = PersonKeypoints(
                track_id=1,
                keypoints=[(100.0 + j + k % 5, 200.0 - j) for j in range(17)],
                scores=[0.9] * 17,
            )
            kp = Keypoints2D(stamp=t, receive_stamp=t, people=[person])
            out.append(("/headset/keypoints", kp))
    return out


def write_cost(folder: Path, seconds: float, repeats: int) -> list[dict]:
    msgs = _messages(seconds)
    rows = []
    for name, every in (("64 KiB chunks only", None), ("+ closed every 1 s of data", 1.0)):
        times, size, chunks = [], 0, 0
        for r in range(repeats):
            path = folder / f"cost_{every}_{r}.mcap"
            t0 = time.perf_counter()
            with SessionWriter(path, META, flush_interval=None) as w:
                next_flush = every
                for topic, m in msgs:
                    if every is not None and m.receive_stamp >= next_flush:
                        w.flush()
                        next_flush += every
                    w.write(topic, m)
                chunks = w.flushes
            times.append(time.perf_counter() - t0)
            size = path.stat().st_size
        s = read_session(path)
        assert s.count() == len(msgs) and not s.problems, s.problems
        rows.append(
            {
                "policy": name,
                "messages": len(msgs),
                "data_s": seconds,
                "file_bytes": size,
                "bytes_per_message": size / len(msgs),
                "write_us_per_message": 1e6 * sorted(times)[len(times) // 2] / len(msgs),
                "timed_flushes": chunks,
            }
        )
    return rows


def kill_loss(folder: Path, interval: str, phases: list[float]) -> dict:
    procs = []
    for i in range(len(phases)):
        path = folder / f"kill_{interval}_{i}.mcap"
        log = open(folder / f"kill_{interval}_{i}.log", "w")  # noqa: SIM115 - closed below
        cmd = [sys.executable, "-m", "xrdt.data.paced_writer", str(path)]
        p = subprocess.Popen([*cmd, "--flush-interval", interval], stdout=log)
        procs.append((p, path, log))
    t0 = time.monotonic()
    for (p, _, _), at in sorted(zip(procs, phases, strict=True), key=lambda x: x[1]):
        time.sleep(max(0.0, at - (time.monotonic() - t0)))
        p.send_signal(signal.SIGKILL)
    losses = []
    for p, path, log in procs:
        p.wait(timeout=10)
        log.close()
        written = [float(x) for x in path.with_suffix(".log").read_text().split()]
        got = read_session(path).messages.get("/headset/pose", [])
        last = got[-1].stamp if got else 0.0
        losses.append({"written_s": written[-1], "lost_s": written[-1] + 1 / 30 - last})
    vals = [x["lost_s"] for x in losses]
    return {
        "flush_interval": interval,
        "kills": len(vals),
        "max_lost_s": max(vals),
        "mean_lost_s": sum(vals) / len(vals),
        "runs": losses,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--out", type=Path, default=Path("out/bench_recording"))
    ap.add_argument("--seconds", type=float, default=600.0, help="data time for part 1")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        cost = write_cost(folder, args.seconds, args.repeats)
        # Kills 3-6.5 s after start (the interpreter takes ~1 s), spread over timer phases.
        phases = [3.0 + 0.35 * i for i in range(10)]
        kills = [kill_loss(folder, "1.0", phases), kill_loss(folder, "none", phases)]
    t = Table(title=f"Recording {args.seconds:g} s of headset streams — {cpu_name()}")
    for c in ("policy", "file size", "bytes / msg", "µs / msg write", "chunks closed by time"):
        t.add_column(c, justify="left" if c == "policy" else "right")
    for r in cost:
        t.add_row(
            r["policy"],
            f"{r['file_bytes'] / 1e6:.2f} MB",
            f"{r['bytes_per_message']:.1f}",
            f"{r['write_us_per_message']:.1f}",
            str(r["timed_flushes"]),
        )
    console.print(t)
    k = Table(title="Data lost by a SIGKILL at 30 messages/s (10 kills at different phases)")
    for c in ("flush_interval", "max lost (s)", "mean lost (s)"):
        k.add_column(c, justify="right")
    for r in kills:
        k.add_row(r["flush_interval"], f"{r['max_lost_s']:.3f}", f"{r['mean_lost_s']:.3f}")
    console.print(k)
    result = {"cpu": cpu_name(), "write_cost": cost, "sigkill": kills}
    (args.out / "recording.json").write_text(json.dumps(result, indent=2))
    console.print(f"wrote {args.out / 'recording.json'}")


if __name__ == "__main__":
    main()
