"""The rosbridge v2 protocol as the hub speaks it: topics and their types, parsing and checking
incoming operations, and encoding outgoing ones (JSON, CBOR, PNG, fragments).

Written here rather than taken from a library because no maintained Python package implements
the server side of rosbridge without ROS itself (rosbridge_suite needs rclpy); the op layout
follows the rosbridge v2 protocol specification (`rosbridge_suite/ROSBRIDGE_PROTOCOL.md`).
"""

from __future__ import annotations

import base64
import functools
import io
import json
import math
import re
from dataclasses import dataclass, field
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from xrdt.twin.messages import SCHEMAS, Msg, normalise_type


class ProtocolError(ValueError):
    """A message the hub refuses; `str(err)` names the problem and goes back in a `status` op."""

    def __init__(self, message: str, op_id: str | None = None) -> None:
        super().__init__(message)
        self.op_id = op_id


# ---- topics -------------------------------------------------------------------------------

#: (topic pattern, type, who publishes it): the contract of DESIGN.md's live twin protocol.
TOPICS: tuple[tuple[str, str, str], ...] = (
    ("/robot/odom", "nav_msgs/msg/Odometry", "robot"),
    ("/robot/cmd_vel", "geometry_msgs/msg/Twist", "hub"),
    ("/headset/<id>/pose", "geometry_msgs/msg/PoseStamped", "headset"),
    ("/headset/<id>/gaze", "xrdt_msgs/msg/EyeGaze", "headset"),
    ("/headset/<id>/keypoints", "xrdt_msgs/msg/Keypoints2D", "headset"),
    ("/headset/<id>/segmentation", "sensor_msgs/msg/Image", "headset"),
    ("/headset/<id>/camera_info", "sensor_msgs/msg/CameraInfo", "headset"),
    ("/people/tracked", "xrdt_msgs/msg/TrackedPersonArray", "tracker"),
    ("/map", "nav_msgs/msg/OccupancyGrid", "robot"),
    ("/scan", "sensor_msgs/msg/LaserScan", "robot"),
    ("/xrdt/goal", "geometry_msgs/msg/PoseStamped", "operator"),
    ("/xrdt/strategy", "xrdt_msgs/msg/StrategyChoice", "operator"),
    ("/xrdt/whatif", "xrdt_msgs/msg/WhatIfResult", "hub"),
    ("/xrdt/decision", "xrdt_msgs/msg/Decision", "hub"),
    ("/xrdt/plan", "nav_msgs/msg/Path", "hub"),
    ("/xrdt/predictions", "xrdt_msgs/msg/PredictionArray", "hub"),
    ("/xrdt/overlays", "xrdt_msgs/msg/OverlayArray", "hub"),
    ("/xrdt/state", "xrdt_msgs/msg/TwinState", "hub"),
)
SERVICES: dict[str, str] = {
    "/xrdt/estop": "std_srvs/srv/SetBool",
    "/xrdt/whatif": "xrdt_msgs/srv/WhatIf",
    "/xrdt/clear_lost": "xrdt_msgs/srv/ClearLost",
    # rosapi's read-only services (twin/rosapi.py), as rosbridge_suite answers them
    "/rosapi/topics": "rosapi_msgs/srv/Topics",
    "/rosapi/topic_type": "rosapi_msgs/srv/TopicType",
    "/rosapi/services": "rosapi_msgs/srv/Services",
    "/rosapi/nodes": "rosapi_msgs/srv/Nodes",
}

_ID = r"[A-Za-z0-9_]{1,64}"
_PATTERNS = [
    (re.compile("^" + re.escape(p).replace(re.escape("<id>"), f"({_ID})") + "$"), t, who)
    for p, t, who in TOPICS
]


# Cached: every publish asks twice (the role check and the publish itself), and a topic name is
# a short string (bounded cache, so a client sending random names cannot grow it).
@functools.lru_cache(maxsize=4096)
def topic_type(topic: str) -> tuple[str, str] | None:
    """(type, publisher) of a protocol topic, None for a topic outside the contract."""
    for pat, t, who in _PATTERNS:
        if pat.match(topic):
            return t, who
    return None


@functools.lru_cache(maxsize=4096)
def headset_id(topic: str) -> str | None:
    m = re.match(f"^/headset/({_ID})/", topic)
    return m.group(1) if m else None


def validate_msg(type_name: str, msg: Any, where: str) -> Msg:
    """The message as its model; ProtocolError naming the first wrong field."""
    model = SCHEMAS.get(normalise_type(type_name))
    if model is None:
        raise ProtocolError(f"{where}: unknown message type {type_name!r}")
    if not isinstance(msg, dict):
        raise ProtocolError(f"{where}: msg must be a JSON object, got {type(msg).__name__}")
    try:
        return model.model_validate(msg)
    except ValidationError as exc:
        e = exc.errors()[0]
        loc = ".".join(str(p) for p in e["loc"]) or "msg"
        raise ProtocolError(f"{where}: {type_name} field {loc}: {e['msg']}") from None


# ---- incoming operations ------------------------------------------------------------------


class Op(BaseModel):
    model_config = ConfigDict(extra="allow")  # clients add fields (latch, queue_size, ...)

    op: str
    id: str | None = None


class Advertise(Op):
    topic: str = Field(min_length=1)
    type: str = Field(min_length=1)


class Unadvertise(Op):
    topic: str = Field(min_length=1)


class Publish(Op):
    topic: str = Field(min_length=1)
    msg: Any


class Subscribe(Op):
    topic: str = Field(min_length=1)
    type: str | None = None
    throttle_rate: int = Field(0, ge=0, description="ms between messages")
    queue_length: int = Field(0, ge=0, le=10_000)
    fragment_size: int | None = Field(None, ge=64, description="bytes (>= 64: no amplification)")
    compression: str = "none"


class Unsubscribe(Op):
    topic: str = Field(min_length=1)


class CallService(Op):
    service: str = Field(min_length=1)
    args: Any = None
    type: str | None = None


class Fragment(Op):
    data: str
    num: int = Field(ge=0)
    total: int = Field(gt=0, le=100_000)


class Auth(Op):
    """`{"op": "auth", "token": "..."}`; rosauth's MAC fields (mac, client, rand, ...) are not
    accepted: the hub stores only hashes of tokens, so it has no secret to check a MAC with."""

    token: str | None = None


class SetLevel(Op):
    level: str = "error"


class Png(Op):
    data: str


OPS: dict[str, type[Op]] = {
    "advertise": Advertise,
    "unadvertise": Unadvertise,
    "publish": Publish,
    "subscribe": Subscribe,
    "unsubscribe": Unsubscribe,
    "call_service": CallService,
    "fragment": Fragment,
    "auth": Auth,
    "set_level": SetLevel,
    "png": Png,
}
COMPRESSIONS = ("none", "png", "cbor")


def _no_constants(name: str) -> Any:
    raise ProtocolError(f"JSON constant {name} is not allowed (numbers must be finite)")


def parse(raw: str | bytes) -> Op:
    """One incoming frame as its op; ProtocolError naming what is wrong. Binary frames are CBOR
    (rosbridge's binary encoding), text frames JSON."""
    try:
        if isinstance(raw, bytes):
            import cbor2

            obj = cbor2.loads(raw)
        else:
            obj = json.loads(raw, parse_constant=_no_constants)
    except ProtocolError:
        raise
    except Exception as exc:
        what = "CBOR" if isinstance(raw, bytes) else "JSON"
        raise ProtocolError(f"malformed {what}: {exc}") from None
    if not isinstance(obj, dict):
        raise ProtocolError(f"a message must be a JSON object, got {type(obj).__name__}")
    op_id = obj.get("id") if isinstance(obj.get("id"), str) else None
    name = obj.get("op")
    if not isinstance(name, str):
        raise ProtocolError("message has no 'op' field", op_id)
    model = OPS.get(name)
    if model is None:
        raise ProtocolError(f"unknown op {name!r}", op_id)
    try:
        op = model.model_validate(obj)
    except ValidationError as exc:
        e = exc.errors()[0]
        loc = ".".join(str(p) for p in e["loc"]) or name
        raise ProtocolError(f"op {name}: field {loc}: {e['msg']}", op_id) from None
    # A relative ROS name is resolved in the root namespace, as rosbridge does: roslibjs asks
    # for `rosapi/topics`, roslibpy for `/rosapi/topics`.
    for name_field in ("topic", "service"):
        value = getattr(op, name_field, None)
        if isinstance(value, str) and not value.startswith("/"):
            setattr(op, name_field, "/" + value)
    if isinstance(op, Subscribe) and op.compression not in COMPRESSIONS:
        raise ProtocolError(
            f"subscribe: compression {op.compression!r} is not supported (use one of "
            f"{', '.join(COMPRESSIONS)})",
            op_id,
        )
    return op


@dataclass
class Reassembly:
    """Incoming `fragment` ops put back together (bounded: `max_bytes` in all, `max_ids` open
    messages; the oldest open message is dropped first)."""

    max_bytes: int
    max_ids: int = 16
    parts: dict[str, dict[int, str]] = field(default_factory=dict)
    totals: dict[str, int] = field(default_factory=dict)

    def add(self, frag: Fragment) -> str | None:
        """The whole message once its last fragment arrived, else None."""
        key = frag.id or ""
        if frag.num >= frag.total:
            raise ProtocolError(f"fragment {frag.num} of {frag.total} is out of range", frag.id)
        if self.totals.setdefault(key, frag.total) != frag.total:
            raise ProtocolError(f"fragments of {key!r} disagree on their total", frag.id)
        parts = self.parts.setdefault(key, {})
        parts[frag.num] = frag.data
        if sum(len(p) for q in self.parts.values() for p in q.values()) > self.max_bytes:
            self.parts.pop(key)
            self.totals.pop(key)
            raise ProtocolError(f"fragmented message {key!r} exceeds {self.max_bytes} bytes")
        while len(self.parts) > self.max_ids:
            old = next(iter(self.parts))
            self.parts.pop(old)
            self.totals.pop(old)
        if len(parts) < frag.total:
            return None
        self.parts.pop(key)
        self.totals.pop(key)
        return "".join(parts[i] for i in range(frag.total))


# ---- outgoing operations ------------------------------------------------------------------


def dumps(obj: dict[str, Any]) -> str:
    """Compact JSON; NaN is never sent."""
    return json.dumps(obj, separators=(",", ":"), allow_nan=False)


def status(message: str, level: str = "error", op_id: str | None = None) -> str:
    out: dict[str, Any] = {"op": "status", "level": level, "msg": message}
    if op_id is not None:
        out["id"] = op_id
    return dumps(out)


def png_encode(text: str) -> str:
    """rosbridge's `png` compression: the JSON text as the RGB bytes of a PNG image (padded with
    newlines, which JSON ignores), base64-encoded."""
    from PIL import Image as PILImage

    raw = text.encode()
    n = max(1, math.ceil(len(raw) / 3))
    width = max(1, math.isqrt(n))
    height = math.ceil(n / width)
    raw += b"\n" * (width * height * 3 - len(raw))
    buf = io.BytesIO()
    PILImage.frombytes("RGB", (width, height), raw).save(buf, "png")
    return base64.b64encode(buf.getvalue()).decode()


def png_decode(data: str, max_bytes: int) -> str:
    from PIL import Image as PILImage

    try:
        img = PILImage.open(io.BytesIO(base64.b64decode(data, validate=True)))
        if img.width * img.height * 3 > max_bytes:
            raise ProtocolError(f"png message decodes to more than {max_bytes} bytes")
        return img.convert("RGB").tobytes().decode().rstrip("\n\x00 ")
    except ProtocolError:
        raise
    except Exception as exc:
        raise ProtocolError(f"png op: undecodable data: {exc}") from None


def encode_publish(
    topic: str, msg: dict[str, Any], compression: str, fragment_size: int | None, seq: int
) -> list[str | bytes]:
    """The frames that carry one published message to a subscriber."""
    body = {"op": "publish", "topic": topic, "msg": msg}
    if compression == "cbor":
        import cbor2

        return [cbor2.dumps(body)]
    text = dumps(body)
    if compression == "png":
        text = dumps({"op": "png", "data": png_encode(text)})
    if fragment_size is None or len(text) <= fragment_size:
        return [text]
    chunks = [text[i : i + fragment_size] for i in range(0, len(text), fragment_size)]
    fid = f"{topic}:{seq}"
    return [
        dumps({"op": "fragment", "id": fid, "data": c, "num": i, "total": len(chunks)})
        for i, c in enumerate(chunks)
    ]
