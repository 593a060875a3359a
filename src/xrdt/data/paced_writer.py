"""A session writer that records headset poses at a fixed real-time rate until it is killed.

`python -m xrdt.data.paced_writer PATH [--rate 30] [--flush-interval 1.0|none]` writes a pose
stamped t = k / rate at wall time t after start and prints each stamp once written (flushed),
so whoever kills it knows what was written; used to measure what a SIGKILL loses
(tests/data/test_recording.py, benchmarks/recording.py).
"""

from __future__ import annotations

import argparse
import time

from xrdt.data.recording import SessionWriter
from xrdt.data.schema import HeadsetPose, SessionMetadata


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("path")
    ap.add_argument("--rate", type=float, default=30.0, help="messages per second")
    ap.add_argument("--flush-interval", default="1.0", help="seconds, or 'none'")
    ap.add_argument("--seconds", type=float, default=60.0, help="stop after this long")
    a = ap.parse_args(argv)
    interval = None if a.flush_interval == "none" else float(a.flush_interval)
    w = SessionWriter(a.path, SessionMetadata(session_id="paced"), flush_interval=interval)
    t0 = time.monotonic()
    k = 0
    while (t := k / a.rate) < a.seconds:
        while time.monotonic() - t0 < t:
            time.sleep(0.002)
        w.write(
            "/headset/pose",
            HeadsetPose(stamp=t, receive_stamp=t, x=t, y=0, z=1.7, yaw=0, pitch=0, roll=0),
        )
        print(f"{t:.6f}", flush=True)
        k += 1
    w.close()


if __name__ == "__main__":
    main()
