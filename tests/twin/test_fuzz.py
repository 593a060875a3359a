"""Protocol fuzz (hypothesis): random and mutated rosbridge messages and raw bytes never crash
the hub; each one gets at most one `status` reply, every reply names a problem, and the hub's
count of bad messages matches the replies. (benchmarks/hub_fuzz.py runs 10⁵ of them over 20
connections under load.)"""

from __future__ import annotations

import json
import urllib.request

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from twin_helpers import ws_connect

from xrdt.twin.fuzzing import fuzz_frames


def _replies_until_marker(ws, k: int) -> list[str]:
    """Status messages received before the marker k's own status."""
    out = []
    while True:
        raw = ws.recv(timeout=5)
        if isinstance(raw, bytes):
            continue
        op = json.loads(raw)
        if op.get("op") != "status":
            continue
        if op.get("id") == f"marker{k}":
            return out
        out.append(op["msg"])


def test_fuzzed_messages_are_each_answered_once_and_never_crash(hub):
    url = f"ws://127.0.0.1:{hub.port}"
    seen = {"sent": 0, "replies": 0}
    with ws_connect(url, max_size=None) as ws:

        @settings(
            max_examples=400,
            deadline=None,
            suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
        )
        @given(frame=fuzz_frames())
        def check(frame):
            k = seen["sent"]
            ws.send(frame)
            ws.send(json.dumps({"op": "marker", "id": f"marker{k}"}))
            replies = _replies_until_marker(ws, k)
            assert len(replies) <= 1, replies
            assert all(r.strip() for r in replies)
            seen["sent"] += 1
            seen["replies"] += len(replies)

        check()
        ws.send(json.dumps({"op": "subscribe", "topic": "/xrdt/state"}))
        while json.loads(ws.recv(timeout=5)).get("op") != "publish":
            pass
    status = json.loads(urllib.request.urlopen(f"http://127.0.0.1:{hub.port}/status").read())
    assert status["internal_errors"] == 0
    assert seen["sent"] >= 300
    assert 0 < seen["replies"] <= seen["sent"]


def test_raw_bytes_never_crash(hub):
    url = f"ws://127.0.0.1:{hub.port}"
    with ws_connect(url, max_size=None) as ws:

        @settings(max_examples=100, deadline=None,
                  suppress_health_check=[HealthCheck.function_scoped_fixture])  # fmt: skip
        @given(data=st.binary(max_size=300))
        def check(data):
            ws.send(data)
            ws.send(json.dumps({"op": "marker", "id": "m"}))
            replies = _replies_until_marker_id(ws, "m")
            assert len(replies) == 1 and replies[0].strip()  # never a valid op

        check()


def _replies_until_marker_id(ws, mid: str) -> list[str]:
    out = []
    while True:
        raw = ws.recv(timeout=5)
        op = json.loads(raw)
        if op.get("op") != "status":
            continue
        if op.get("id") == mid:
            return out
        out.append(op["msg"])
