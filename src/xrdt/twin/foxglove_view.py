"""The twin in Foxglove: the same tick drawn in Foxglove's schemas, served live through
`foxglove-sdk` (`xrdt serve --foxglove [PORT]`) and written into the hub's recording, so that the
live view and a recorded file open with one layout (`docs/foxglove_layout.json`).

Topics (all in the `map` frame):
* `/xrdt/scene` (`foxglove.SceneUpdate`): walls and obstacles, the robot's footprint (red when
  held), people, each person's predicted mean path with 2σ ellipses along it, lost people's
  regions (magenta), the plan, and 32 of the planner's sampled rollouts.
* `/tf` (`foxglove.FrameTransforms`): map → base_link, the robot's pose.
* `/xrdt/metrics` (JSON): per tick the largest collision risk, commanded v and ω, distance to the
  nearest person, the tick's compute time and the watchdog state, for the Plot panels.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from xrdt.twin.state import Snapshot
from xrdt.twin.tick import TickOutput

SCENE, TF, METRICS = "/xrdt/scene", "/tf", "/xrdt/metrics"
ELLIPSE_EVERY = 5  # a 2σ ellipse every this many predicted steps (and at the last)

METRICS_SCHEMA: dict[str, Any] = {
    "type": "object",
    "title": "xrdt.Metrics",
    "properties": {
        "t": {"type": "number", "description": "hub time, s"},
        "tick": {"type": "integer"},
        "risk_max": {"type": "number", "description": "largest collision probability"},
        "v": {"type": "number", "description": "commanded speed, m/s"},
        "omega": {"type": "number", "description": "commanded turn rate, rad/s"},
        "min_distance": {"type": "number", "description": "robot to nearest person, m"},
        "tick_ms": {"type": "number"},
        "held": {"type": "boolean"},
    },
}

# the metrics channel: topic, schema name, schema encoding, schema, message encoding
_METRICS_CHANNEL = (
    METRICS,
    "xrdt.Metrics",
    "jsonschema",
    json.dumps(METRICS_SCHEMA).encode(),
    "json",
)


@dataclass
class ViewMessage:
    """One message of the view: topic, schema (name, encoding, bytes), encoding and payload."""

    topic: str
    schema_name: str
    schema_encoding: str
    schema: bytes
    encoding: str
    data: bytes


def _color(r: float, g: float, b: float, a: float = 1.0) -> Any:
    from foxglove.messages import Color

    return Color(r=r, g=g, b=b, a=a)


def _line(points: Any, z: float, color: Any, width: float, kind: str) -> Any:
    from foxglove.messages import LinePrimitive, LinePrimitiveLineType, Point3

    return LinePrimitive(
        type=getattr(LinePrimitiveLineType, kind),
        thickness=width,
        points=[Point3(x=float(p[0]), y=float(p[1]), z=z) for p in points],
        color=color,
    )


def _pose(x: float, y: float, z: float, yaw: float = 0.0) -> Any:
    from foxglove.messages import Pose, Quaternion, Vector3

    return Pose(
        position=Vector3(x=x, y=y, z=z),
        orientation=Quaternion(x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2)),
    )


def ellipse_points(centre: np.ndarray, cov: np.ndarray, k: float = 2.0, n: int = 24) -> np.ndarray:
    """(n, 2) points on the k-σ ellipse of a 2x2 covariance around `centre`."""
    vals, vecs = np.linalg.eigh(0.5 * (cov + cov.T))
    radii = k * np.sqrt(np.clip(vals, 0.0, None))
    a = np.linspace(0.0, 2 * math.pi, n, endpoint=False)
    circle = np.stack([np.cos(a), np.sin(a)], -1) * radii
    return centre + circle @ vecs.T


class SceneBuilder:
    """Builds a tick's view messages; the world's entity is built once."""

    def __init__(self, world: Any, radius: float) -> None:
        self.radius = radius
        self._walls = self._world_lines(world)

    @staticmethod
    def _world_lines(world: Any) -> list[Any]:
        grey = _color(0.55, 0.55, 0.6)
        lines = []
        for poly in world.polygons:
            p = np.asarray(poly, float)
            lines.append(_line(p, 0.0, grey, 0.04, "LineLoop"))
            lines.append(_line(p, 1.0, grey, 0.02, "LineLoop"))
            posts = [
                q
                for v in p
                for q in ((v[0], v[1], 0.0), (v[0], v[1], 1.0))  # vertical edges
            ]
            from foxglove.messages import LinePrimitive, LinePrimitiveLineType, Point3

            lines.append(
                LinePrimitive(
                    type=LinePrimitiveLineType.LineList,
                    thickness=0.02,
                    points=[Point3(x=float(a), y=float(b), z=float(c)) for a, b, c in posts],
                    color=grey,
                )
            )
        return lines

    def messages(
        self, out: TickOutput, snap: Snapshot, command: np.ndarray, held: bool
    ) -> list[ViewMessage]:
        from foxglove.messages import (
            CylinderPrimitive,
            FrameTransform,
            FrameTransforms,
            Quaternion,
            SceneEntity,
            SceneUpdate,
            TextPrimitive,
            Timestamp,
            Vector3,
        )

        ts = Timestamp.from_epoch_secs(out.t)
        ents = [SceneEntity(timestamp=ts, frame_id="map", id="world", lines=self._walls)]
        blue, red = _color(0.12, 0.47, 0.71), _color(0.8, 0.1, 0.1)
        if snap.robot is not None:
            r = snap.robot
            ents.append(
                SceneEntity(
                    timestamp=ts,
                    frame_id="map",
                    id="robot",
                    cylinders=[
                        CylinderPrimitive(
                            pose=_pose(float(r[0]), float(r[1]), 0.2, float(r[2])),
                            size=Vector3(x=2 * self.radius, y=2 * self.radius, z=0.4),
                            bottom_scale=1.0,
                            top_scale=1.0,
                            color=red if held else _color(0.12, 0.47, 0.71, 0.8),
                        )
                    ],
                    lines=[
                        _line(
                            [
                                (r[0], r[1]),
                                (
                                    r[0] + self.radius * math.cos(r[2]),
                                    r[1] + self.radius * math.sin(r[2]),
                                ),
                            ],
                            0.42,
                            _color(1, 1, 1),
                            0.04,
                            "LineStrip",
                        )
                    ],
                    texts=[
                        TextPrimitive(
                            pose=_pose(float(r[0]), float(r[1]), 0.9),
                            billboard=True,
                            font_size=14.0,
                            scale_invariant=True,
                            color=_color(1, 1, 1),
                            text="HOLD" if held else out.status,
                        )
                    ],
                )
            )
        people = [
            CylinderPrimitive(
                pose=_pose(float(p[0]), float(p[1]), 0.85),
                size=Vector3(x=0.5, y=0.5, z=1.7),
                bottom_scale=1.0,
                top_scale=1.0,
                color=_color(1.0, 0.5, 0.05, 0.9),
            )
            for _, p in sorted(snap.people.items())
        ]
        ents.append(SceneEntity(timestamp=ts, frame_id="map", id="people", cylinders=people))
        # Lost people: the outline of where they could be, and a label where last seen.
        magenta = _color(0.85, 0.1, 0.75, 0.9)
        lost_lines, lost_texts = [], []
        for tid, lost in sorted(snap.lost.items()):
            if len(lost.outline):
                lost_lines.append(_line(lost.outline, 0.03, magenta, 0.05, "LineLoop"))
            lost_texts.append(
                TextPrimitive(
                    pose=_pose(float(lost.last[0]), float(lost.last[1]), 1.0),
                    billboard=True,
                    font_size=12.0,
                    scale_invariant=True,
                    color=magenta,
                    text=f"lost {tid} ({snap.t - lost.since:.0f} s)",
                )
            )
        ents.append(SceneEntity(timestamp=ts, frame_id="map", id="lost", lines=lost_lines,
                                texts=lost_texts))  # fmt: skip
        pred_lines = []
        orange, faint = _color(1.0, 0.5, 0.05), _color(1.0, 0.5, 0.05, 0.45)
        for h, tid in enumerate(out.track_ids):
            if tid in out.lost_ids:
                continue
            path = out.mean[h]
            if not len(path):
                continue
            pred_lines.append(_line(path, 0.05, orange, 0.05, "LineStrip"))
            if out.cov is not None:
                steps = sorted({*range(ELLIPSE_EVERY - 1, len(path), ELLIPSE_EVERY), len(path) - 1})
                for k in steps:
                    pts = ellipse_points(path[k], out.cov[h, k])
                    pred_lines.append(_line(pts, 0.05, faint, 0.025, "LineLoop"))
        ents.append(SceneEntity(timestamp=ts, frame_id="map", id="predictions", lines=pred_lines))
        plan_lines = []
        if out.rollouts is not None:
            grey = _color(0.6, 0.7, 0.8, 0.35)
            plan_lines += [_line(r, 0.02, grey, 0.012, "LineStrip") for r in out.rollouts]
        if len(out.plan):
            plan_lines.append(_line(out.plan[:, :2], 0.06, blue, 0.07, "LineStrip"))
        ents.append(SceneEntity(timestamp=ts, frame_id="map", id="plan", lines=plan_lines))
        msgs = [_proto(SCENE, SceneUpdate(entities=ents))]
        if snap.robot is not None:
            r = snap.robot
            yaw = float(r[2])
            tf = FrameTransform(
                timestamp=ts,
                parent_frame_id="map",
                child_frame_id="base_link",
                translation=Vector3(x=float(r[0]), y=float(r[1]), z=0.0),
                rotation=Quaternion(x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2)),
            )
            msgs.append(_proto(TF, FrameTransforms(transforms=[tf])))
        msgs.append(
            ViewMessage(*_METRICS_CHANNEL, json.dumps(metrics(out, snap, command, held)).encode())
        )
        return msgs


def metrics(out: TickOutput, snap: Snapshot, command: np.ndarray, held: bool) -> dict[str, Any]:
    dmin = math.inf
    if snap.robot is not None and snap.people:
        pos = np.array(list(snap.people.values()))[:, :2]
        dmin = float(np.min(np.linalg.norm(pos - snap.robot[:2], axis=1)))
    return {
        "t": out.t,
        "tick": out.tick,
        "risk_max": max(out.risk, default=0.0),
        "v": float(command[0]),
        "omega": float(command[1]),
        "min_distance": dmin if math.isfinite(dmin) else -1.0,
        "tick_ms": out.compute_ms,
        "held": held,
    }


def view_channels() -> list[tuple[str, str, str, bytes, str]]:
    """The view's channels: (topic, schema name, schema encoding, schema, message encoding)."""
    from foxglove.messages import FrameTransforms, SceneUpdate

    out = []
    for topic, cls in ((SCENE, SceneUpdate), (TF, FrameTransforms)):
        s = cls.get_schema()
        out.append((topic, s.name, s.encoding, bytes(s.data), "protobuf"))
    out.append(_METRICS_CHANNEL)
    return out


def _proto(topic: str, msg: Any) -> ViewMessage:
    s = type(msg).get_schema()
    return ViewMessage(topic, s.name, s.encoding, bytes(s.data), "protobuf", bytes(msg.encode()))


class FoxgloveServer:
    """A foxglove-sdk WebSocket server with the view's channels (loopback unless told).

    The channels are made before the server starts: foxglove-sdk (0.30) sends a channel's
    advertisement to a connected client before it records the channel as advertised to it, so a
    client that subscribes at once to a channel made while it is connected can be told "unknown
    channel" (`connected_client.rs`, `advertise_channels`). A client that connects to existing
    channels is sent them before its messages are read, which has no such race."""

    def __init__(self, host: str, port: int, name: str = "xrdt twin") -> None:
        import foxglove

        self._fg = foxglove
        self.context = foxglove.Context()
        self._channels: dict[str, Any] = {}
        for topic, schema_name, schema_encoding, schema, encoding in view_channels():
            self._channel(topic, schema_name, schema_encoding, schema, encoding)
        self.server = foxglove.start_server(name=name, host=host, port=port, context=self.context)
        self.port = self.server.port

    def _channel(
        self, topic: str, schema_name: str, schema_encoding: str, schema: bytes, encoding: str
    ) -> Any:
        s = self._fg.Schema(name=schema_name, encoding=schema_encoding, data=schema)
        ch = self._channels[topic] = self._fg.Channel(
            topic, schema=s, message_encoding=encoding, context=self.context
        )
        return ch

    def log(self, msgs: list[ViewMessage], t: float) -> None:
        for m in msgs:
            ch = self._channels.get(m.topic) or self._channel(
                m.topic, m.schema_name, m.schema_encoding, m.schema, m.encoding
            )
            ch.log(m.data, log_time=int(t * 1e9))

    def close(self) -> None:
        self.server.stop()


def layout() -> Any:
    """The Foxglove layout of the view (`docs/foxglove_layout.json`, `xrdt foxglove-layout`):
    the 3D scene from above, fixed in `map`, beside plots of risk, speed and distance, and the
    watchdog state."""
    import foxglove.layouts as L

    def series(field: str, label: str, color: str) -> Any:
        return L.PlotSeries(
            value=f"{METRICS}.{field}", label=label, color=color, enabled=True,
            timestamp_method="receiveTime",
        )  # fmt: skip

    scene = L.ThreeDeePanel(
        title="Twin (map)",
        config=L.ThreeDeeConfig(
            follow_tf="map",
            follow_mode="follow-none",
            topics={SCENE: L.BaseRendererSceneUpdateTopicSettings(visible=True)},
            camera_state=L.ThreeDeeCameraState(
                distance=22.0,
                perspective=True,
                phi=25.0,
                target=(8.0, 0.0, 0.0),
                theta_offset=90.0,
                fovy=45.0,
            ),
        ),
    )

    def plot(title: str, *s: Any, y_min: float | None = None, y_max: float | None = None) -> Any:
        return L.PlotPanel(
            title=title,
            config=L.PlotConfig(
                paths=list(s),
                show_legend=True,
                legend_display="floating",
                min_y_value=y_min,
                max_y_value=y_max,
                is_synced=True,
            ),
        )

    plots = L.SplitContainer(
        direction="column",
        items=[
            L.SplitItem(content=plot("Risk", series("risk_max", "max P(collision)", "#d62728"),
                                     y_min=0.0, y_max=1.0)),
            L.SplitItem(content=plot("Command", series("v", "v (m/s)", "#1f77b4"),
                                     series("omega", "ω (rad/s)", "#2ca02c"))),
            L.SplitItem(content=plot("Distance", series("min_distance", "nearest person (m)",
                                                        "#ff7f0e"), y_min=0.0)),
            L.SplitItem(content=plot("Tick", series("tick_ms", "compute (ms)", "#7f7f7f"),
                                     y_min=0.0)),
        ],
    )  # fmt: skip
    return L.Layout(
        content=L.SplitContainer(
            direction="row",
            items=[L.SplitItem(proportion=2.0, content=scene), L.SplitItem(content=plots)],
        )
    )
