"""Property-based fuzz of every message type a client may publish (hypothesis, from the JSON
schemas the hub serves at /schemas, with hostile leaves mixed in: 1e200, 1e308, 400-digit
integers, zero quaternions): each message is answered at most once, nothing raises inside the
hub, the twin's state stays readable, and the hub keeps planning."""

from __future__ import annotations

import json

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from twin_helpers import wait_for, ws_connect

from xrdt.twin import messages as m
from xrdt.twin.config import HubConfig
from xrdt.twin.hub import HubThread
from xrdt.twin.protocol import TOPICS

from_schema = pytest.importorskip(
    "hypothesis_jsonschema", reason="hypothesis-jsonschema (the dev extra) is not installed"
).from_schema

HOSTILE = st.sampled_from([1e200, -1e308, 0, 10**400, -(10**30), 1e-320, "x" * 300, None, [], {}])


def _poison(msg, draw_path, value):
    """msg with the leaf at draw_path (a list of keys / indices) replaced by value."""
    if not draw_path or not isinstance(msg, dict | list):
        return value
    key, rest = draw_path[0], draw_path[1:]
    if isinstance(msg, dict) and msg:
        k = list(msg)[key % len(msg)]
        return {**msg, k: _poison(msg[k], rest, value)}
    if isinstance(msg, list) and msg:
        i = key % len(msg)
        return [*msg[:i], _poison(msg[i], rest, value), *msg[i + 1 :]]
    return msg


def _messages():
    """(topic, msg) for every topic clients publish: schema-valid or with one hostile leaf."""
    per_topic = []
    for pattern, type_name, who in TOPICS:
        # /map and /scan rebuild the world's obstacle polygons on the hub's loop (seconds for
        # a large random grid): test_environment.py covers them, bounded.
        if who == "hub" or pattern in ("/map", "/scan"):
            continue
        topic = pattern.replace("<id>", "fz")
        valid = from_schema(m.SCHEMAS[type_name].model_json_schema())
        poisoned = st.builds(
            _poison, valid, st.lists(st.integers(0, 50), min_size=1, max_size=6), HOSTILE
        )
        per_topic.append(st.tuples(st.just(topic), st.one_of(valid, poisoned)))
    return st.one_of(per_topic)


def test_every_message_type_fuzzed_from_its_schema_leaves_the_hub_planning():
    cfg = HubConfig(port=0, tick_process=False, insecure_local=True, peds=0,
                    rate_limit=1e5, rate_burst=1e5, role_rate_limit=1e6,
                    total_rate_limit=1e6)  # fmt: skip
    with HubThread(cfg) as h, ws_connect(f"ws://127.0.0.1:{h.port}", max_size=None) as ws:
        seen = {"sent": 0, "refused": 0}

        @settings(
            max_examples=300,
            deadline=None,
            suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much],
        )
        @given(item=_messages())
        def check(item):
            topic, msg = item
            k = seen["sent"]
            ws.send(json.dumps({"op": "publish", "topic": topic, "msg": msg, "id": f"p{k}"}))
            ws.send(json.dumps({"op": "marker", "id": f"m{k}"}))  # an unknown op: one status
            replies = []
            while True:
                op = json.loads(ws.recv(timeout=10))
                if op.get("op") != "status":
                    continue
                if op.get("id") == f"m{k}":
                    break
                replies.append(op["msg"])
            assert len(replies) <= 1, replies
            assert all("internal error" not in r for r in replies), replies
            seen["sent"] += 1
            seen["refused"] += len(replies)

        check()
        ticks = h.call(lambda: h.hub.ticks)
        why = lambda: h.call(lambda: (h.hub.ticks, h.hub.reasons, h.hub.misses))  # noqa: E731
        wait_for(lambda: h.call(lambda: h.hub.ticks) > ticks + 5, 10, f"five more ticks {why()}")
        assert h.call(lambda: h.hub.internal_errors) == 0
        assert h.call(lambda: h.hub.loop_errors) == 0
        h.call(lambda: h.hub.state.snapshot(1e9, commit=False))  # the state is readable
        print(f"\n{seen['sent']} fuzzed messages of every client type, {seen['refused']} refused")
        assert seen["sent"] >= 200 and 0 < seen["refused"] < seen["sent"]
