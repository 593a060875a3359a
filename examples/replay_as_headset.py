"""Replay a headset from a hub recording as if it were the headset: a stock roslibpy client that
advertises `/headset/<id>/*` and publishes the recorded messages at their recorded pace, stamps
moved to now. The path a Unity app takes (docs/headset.md), testable without a headset.

    python examples/replay_as_headset.py RECORDING.mcap --url ws://127.0.0.1:9090 \\
        [--headset 0] [--as quest1]     # the token in XRDT_TOKEN (xrdt token new --role headset)

RECORDING is a hub recording (`xrdt serve --record`, `xrdt live`); --headset picks one of its
headsets (default: the first), --as renames it. Prints the messages sent per topic.
"""

from __future__ import annotations

import argparse
import copy
import math
import os
import time
from collections import Counter
from typing import Any

import roslibpy

from xrdt.twin.protocol import headset_id
from xrdt.twin.record import read_recording


def _shift(msg: dict[str, Any], dt: float) -> dict[str, Any]:
    """The message with its header stamp moved by dt s (a stamp of 0 stays 0: "unstamped")."""
    out = copy.deepcopy(msg)
    st = out.get("header", {}).get("stamp")
    if st and (st.get("sec") or st.get("nanosec")):
        ns = st["sec"] * 1_000_000_000 + st["nanosec"] + round(dt * 1e9)
        st["sec"], st["nanosec"] = divmod(ns, 1_000_000_000)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("recording")
    ap.add_argument("--url", default="ws://127.0.0.1:9090", help="the hub (ws:// or wss://)")
    ap.add_argument(
        "--token",
        default=os.environ.get("XRDT_TOKEN"),
        help="a headset token (role headset); default: $XRDT_TOKEN (a command line shows in ps)",
    )
    ap.add_argument("--headset", default=None, help="which recorded headset (default: first)")
    ap.add_argument("--as", dest="as_id", default=None, help="publish under this headset id")
    ap.add_argument("--duration", type=float, default=math.inf, help="stop after this many s")
    a = ap.parse_args()

    rec = read_recording(a.recording)
    found = [r for r in rec.records if r.direction == "in" and headset_id(r.topic)]
    ids = sorted({headset_id(r.topic) for r in found})
    if not ids:
        raise SystemExit(f"{a.recording} has no headset streams")
    hid = a.headset or ids[0]
    if hid not in ids:
        raise SystemExit(f"headset {hid!r} is not in the recording (it has {', '.join(ids)})")
    rows = [r for r in found if headset_id(r.topic) == hid]
    out_id = a.as_id or hid

    url = a.url + (("&" if "?" in a.url else "/?") + f"token={a.token}" if a.token else "")
    ros = roslibpy.Ros(host=url)
    ros.run(timeout=20)
    topics: dict[str, roslibpy.Topic] = {}
    for r in rows:
        name = r.topic.replace(f"/headset/{hid}/", f"/headset/{out_id}/", 1)
        if name not in topics:
            topics[name] = roslibpy.Topic(ros, name, r.type_name)
            topics[name].advertise()
    sent: Counter[str] = Counter()
    span: dict[str, list[float]] = {}  # topic → [first, last] recorded time sent
    t_rec0, t0 = rows[0].t, time.time()
    try:
        for r in rows:
            if r.t - t_rec0 > a.duration:
                break
            due = t0 + (r.t - t_rec0)
            time.sleep(max(0.0, due - time.time()))
            name = r.topic.replace(f"/headset/{hid}/", f"/headset/{out_id}/", 1)
            topics[name].publish(roslibpy.Message(_shift(r.data, t0 - t_rec0)))
            sent[name] += 1
            span.setdefault(name, [r.t, r.t])[1] = r.t
    finally:
        time.sleep(0.2)
        ros.close()
    for name, n in sorted(sent.items()):
        first, last = span[name]
        rate = (n - 1) / (last - first) if last > first else 0.0
        print(f"{name}: {n} messages ({rate:.1f} Hz)")


if __name__ == "__main__":
    main()
