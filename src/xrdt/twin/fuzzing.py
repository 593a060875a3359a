"""Hypothesis strategies of hub input for fuzzing (`tests/twin/test_fuzz.py`,
`benchmarks/hub_fuzz.py`): random ops with random fields, valid protocol messages with one leaf
replaced by a random JSON value, random text and random bytes. Needs hypothesis (the dev
extra)."""

from __future__ import annotations

import json
from typing import Any


def _good() -> dict[str, dict[str, Any]]:
    return {
        "/robot/odom": {"pose": {"pose": {"position": {"x": 1.0, "y": 0.0, "z": 0.0}}}},
        "/xrdt/goal": {"header": {"frame_id": "map"}, "pose": {"position": {"x": 3.0}}},
        "/people/tracked": {"people": [{"id": 1, "position": {"x": 4.0, "y": 0.0, "z": 0.0}}]},
    }


def fuzz_frames() -> Any:
    """A hypothesis strategy of text frames: random ops with random fields, valid protocol
    messages with one leaf replaced by a random JSON value, and random text."""
    from hypothesis import strategies as st

    from xrdt.twin.messages import SCHEMAS
    from xrdt.twin.protocol import OPS, TOPICS

    leaf = (
        st.none() | st.booleans() | st.integers(-(2**70), 2**70)
        | st.floats(allow_nan=True, allow_infinity=True) | st.text(max_size=12)
    )  # fmt: skip
    value = st.recursive(
        leaf,
        lambda c: st.lists(c, max_size=4) | st.dictionaries(st.text(max_size=8), c, max_size=4),
        max_leaves=12,
    )
    topics = st.sampled_from([t.replace("<id>", "3") for t, _, _ in TOPICS] + ["/x", ""])
    fields = {
        "id": st.text(max_size=8), "topic": topics | st.text(max_size=10), "msg": value,
        "type": st.sampled_from(sorted(SCHEMAS)) | st.text(max_size=10),
        "throttle_rate": st.integers(-5, 10_000), "queue_length": st.integers(-5, 50_000),
        "compression": st.sampled_from(["none", "png", "cbor", "zip"]),
        "fragment_size": st.integers(-1, 1000), "service": st.sampled_from(["/xrdt/estop", "/x"]),
        "args": value, "data": st.text(max_size=30), "num": st.integers(-2, 5),
        "total": st.integers(-2, 5),
    }  # fmt: skip
    ops = st.fixed_dictionaries(
        {"op": st.sampled_from([*OPS, "bogus", ""])},
        optional=fields,
    )
    good = _good()

    def mutate(base: dict[str, Any], path: list[str], new: Any) -> dict[str, Any]:
        out = json.loads(json.dumps(base))
        node = out
        for key in path[:-1]:
            node = node.setdefault(key, {}) if isinstance(node, dict) else node
        if isinstance(node, dict) and path:
            node[path[-1]] = new
        return out

    paths = st.lists(
        st.sampled_from(["header", "stamp", "sec", "pose", "position", "x", "people", "id"]),
        min_size=1, max_size=4,
    )  # fmt: skip
    mutated = st.builds(
        lambda topic, path, new: {"op": "publish", "topic": topic,
                                  "msg": mutate(good[topic], path, new)},
        st.sampled_from(sorted(good)), paths, value,
    )  # fmt: skip
    as_text = (ops | mutated).map(lambda d: json.dumps(d, allow_nan=True))
    return as_text | st.text(max_size=60)


def binary_frames() -> Any:
    """Random bytes (sent as binary frames: the hub's CBOR path)."""
    from hypothesis import strategies as st

    return st.binary(max_size=300)


def sample(strategy: Any, n: int, seed: int = 0) -> list[Any]:
    """n examples of a strategy, generated (not shrunk) with a fixed seed."""
    from hypothesis import Phase, given, settings
    from hypothesis import seed as hseed

    out: list[Any] = []

    @hseed(seed)
    @settings(max_examples=n, phases=[Phase.generate], database=None, deadline=None)
    @given(strategy)
    def collect(x: Any) -> None:
        out.append(x)

    collect()
    return out
