"""The hub's recording: every message in and out, and the hub's own events, in one MCAP file.

* Inbound messages on their topic, one channel per sending client (channel metadata
  `direction=in`, `client=<id>`), logged at the hub's receive stamp with the sender's stamp as
  publish time; outbound ones on their topic (`direction=out`). Messages are the rosbridge JSON
  of their ROS type, with that type's JSON schema (`jsonschema` encoding), so Foxglove opens the
  file and shows them by type.
* `/xrdt/events`: tick starts (the instant each tick snapshotted the twin), client connects and
  disconnects, estop calls, lost people cleared by an operator: with the inputs, what
  `xrdt replay` needs to run the same ticks.
* The hub's configuration is the `hub_config` metadata record.
* Chunks are closed every second (`data.recording.SessionWriter`), so a hub killed with SIGKILL
  leaves every complete chunk readable.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict

from xrdt.data.recording import SessionWriter, read_session
from xrdt.data.schema import SessionMetadata
from xrdt.twin.config import HubConfig
from xrdt.twin.messages import SCHEMAS

EVENTS = "/xrdt/events"
EVENT_TYPE = "xrdt_msgs/msg/HubEvent"


class HubEvent(BaseModel):
    """xrdt_msgs/msg/HubEvent: something the hub did that is not a message (recorded only)."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    kind: Literal["tick", "connect", "disconnect", "estop", "strategy", "clear_lost"]
    t: float
    tick: int = -1
    client: str = ""
    value: bool = False
    name: str = ""  # the strategy the hub chose itself (`auto_strategy`); who cleared
    ids: list[int] = []  # clear_lost: the track ids cleared
    samples: int = 0  # tick: the planner's samples (twin/anytime.py; 0: all K)


def _schema(name: str) -> bytes:
    model = HubEvent if name == EVENT_TYPE else SCHEMAS[name]
    return json.dumps(model.model_json_schema()).encode()


class HubRecorder:
    """Writes a hub's traffic (`xrdt serve --record FILE`)."""

    def __init__(self, path: str | Path, cfg: HubConfig, flush_interval: float = 1.0) -> None:
        self.path = Path(path)
        meta = SessionMetadata(session_id=self.path.stem, description="xrdt twin hub recording")
        self.writer = SessionWriter(self.path, meta, flush_interval=flush_interval)
        self.writer.add_metadata("hub_config", {"json": cfg.model_dump_json()})
        self.messages = 0

    def inbound(
        self, topic: str, type_name: str, client: str, data: bytes, receive: float, sent: float
    ) -> None:
        self.writer.write_json(
            topic,
            type_name,
            lambda: _schema(type_name),
            data,
            receive,
            sent,
            {"direction": "in", "client": client},
        )
        self.messages += 1

    def outbound(self, topic: str, type_name: str, data: bytes, t: float) -> None:
        self.writer.write_json(
            topic, type_name, lambda: _schema(type_name), data, t, t, {"direction": "out"}
        )
        self.messages += 1

    def view(self, msgs: list[Any], t: float) -> None:
        """The tick's Foxglove view (`twin.foxglove_view.ViewMessage`s), on `direction=view`
        channels that `read_recording` and `xrdt replay` skip."""
        for m in msgs:
            self.writer.write_encoded(
                m.topic, m.schema_name, m.schema_encoding, m.schema, m.encoding, m.data, t,
                {"direction": "view"},
            )  # fmt: skip

    def event(self, ev: HubEvent) -> None:
        self.writer.write_json(
            EVENTS,
            EVENT_TYPE,
            lambda: _schema(EVENT_TYPE),
            ev.model_dump_json().encode(),
            ev.t,
            ev.t,
            {"direction": "event"},
        )

    def close(self) -> None:
        self.writer.close()


@dataclass
class Record:
    """One recorded item in hub order: direction ("in", "out", "event"), topic, type, client
    ("" unless inbound), receive time (s) and the decoded JSON."""

    direction: str
    topic: str
    type_name: str
    client: str
    t: float
    data: Any


@dataclass
class Recording:
    config: HubConfig
    records: list[Record]
    problems: list[str]
    truncated: bool


def read_recording(path: str | Path) -> Recording:
    """A hub recording in the order the hub handled it; ValueError when the file holds no hub
    configuration (not a hub recording, or its first chunk is lost)."""
    s = read_session(path, keep_raw=True)
    meta = s.extra.get("hub_config")
    if meta is None or "json" not in meta:
        why = "; ".join(s.problems) or "no hub_config metadata"
        raise ValueError(f"{path} is not a readable xrdt hub recording ({why})")
    cfg = HubConfig.model_validate_json(meta["json"])
    records = [
        Record(
            r.channel.get("direction", ""),
            r.topic,
            r.schema,
            r.channel.get("client", ""),
            r.log_time,
            json.loads(r.data),
        )
        for r in sorted(s.raw, key=lambda r: r.sequence)
    ]
    return Recording(cfg, records, list(s.problems), s.truncated)


def export_sessions(path: str | Path, out: str | Path) -> list[Path]:
    """Each headset of a hub recording as a session in the data pipeline's schema
    (`/headset/pose`, `/headset/gaze`, `/headset/keypoints`, `/headset/intrinsics`,
    `/headset/segmentation`, as `xrdt synth` writes them), one MCAP file per headset in `out`:
    what `data.sync.synchronise`, `xrdt train` and `xrdt eval` read. Returns the files."""
    import numpy as np

    from xrdt.data.recording import Frame
    from xrdt.data.schema import CameraIntrinsics, EyeGaze, HeadsetPose, Keypoints2D
    from xrdt.data.schema import PersonKeypoints as SessionKeypoints
    from xrdt.twin import messages as m
    from xrdt.twin.protocol import headset_id, validate_msg

    rec = read_recording(path)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    by_headset: dict[str, list[Record]] = {}
    for r in rec.records:
        hid = headset_id(r.topic) if r.direction == "in" else None
        if hid is not None:
            by_headset.setdefault(hid, []).append(r)
    files = []
    stem = Path(path).stem
    for hid, records in sorted(by_headset.items()):
        meta = SessionMetadata(
            session_id=f"{stem}-{hid}",
            subject=f"headset {hid}",
            description=f"headset {hid} of the hub recording {Path(path).name}",
        )
        file = out / f"{stem}_{hid}.mcap"
        with SessionWriter(file, meta) as w:
            for r in records:
                msg: Any = validate_msg(r.type_name, r.data, r.topic)
                kind = r.topic.rsplit("/", 1)[1]
                sent = msg.header.stamp.to_sec() or r.t
                t = {"stamp": sent, "receive_stamp": r.t}
                if kind == "pose":
                    p, q = msg.pose.position, msg.pose.orientation
                    w.write("/headset/pose", HeadsetPose(
                        **t, x=p.x, y=p.y, z=p.z, yaw=q.yaw(), pitch=q.pitch(), roll=0.0
                    ))  # fmt: skip
                elif kind == "gaze":
                    ok = msg.valid and msg.u is not None and msg.v is not None
                    w.write("/headset/gaze", EyeGaze(
                        **t, u=msg.u if ok else 0.0, v=msg.v if ok else 0.0, valid=ok
                    ))  # fmt: skip
                elif kind == "keypoints":
                    people = [
                        SessionKeypoints(
                            track_id=person.id,
                            keypoints=[(k.x, k.y) for k in person.keypoints],
                            scores=[k.score for k in person.keypoints],
                        )
                        for person in msg.people
                    ]
                    w.write("/headset/keypoints", Keypoints2D(**t, people=people))
                elif kind == "camera_info":
                    assert isinstance(msg, m.CameraInfo)
                    k = msg.k
                    w.write("/headset/intrinsics", CameraIntrinsics(
                        **t, width=msg.width, height=msg.height, fx=k[0], fy=k[4], cx=k[2], cy=k[5]
                    ))  # fmt: skip
                elif kind == "segmentation":
                    w.write_frame(
                        "/headset/segmentation", Frame(sent, r.t, np.asarray(msg.pixels()))
                    )
        files.append(file)
    return files
