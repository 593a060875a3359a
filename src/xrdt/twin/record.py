"""The hub's recording: every message in and out, and the hub's own events, in one MCAP file.

* Inbound messages on their topic, one channel per sending client (channel metadata
  `direction=in`, `client=<id>`), logged at the hub's receive stamp with the sender's stamp as
  publish time; outbound ones on their topic (`direction=out`). Messages are the rosbridge JSON
  of their ROS type, with that type's JSON schema (`jsonschema` encoding), so Foxglove opens the
  file and shows them by type.
* `/xrdt/events`: tick starts (the instant each tick snapshotted the twin), client connects and
  disconnects, estop calls: with the inputs, what `xrdt replay` needs to run the same ticks.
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

    kind: Literal["tick", "connect", "disconnect", "estop"]
    t: float
    tick: int = -1
    client: str = ""
    value: bool = False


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
