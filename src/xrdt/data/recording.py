"""Sessions as MCAP files (the `mcap` library).

* JSON channels, one per topic, with the pydantic model's JSON schema (schema name `xrdt.<Type>`).
* `Frame` channels (egocentric images, segmentation maps) in compact binary: a 28-byte header
  `<ddIIi` (stamp, receive_stamp, width, height, channels) followed by the raw uint8 pixels.
* Chunks are zstd-compressed with a CRC of their contents and closed at 64 KiB or at least every
  `flush_interval` seconds (default 1 s, by a background timer), so a writer killed at any moment
  loses at most the last second of data.
* `read_session` never raises on a damaged file and never returns data that was not written:
  every chunk's CRC is checked before its messages are used, every length field is bounded by the
  file before anything is allocated, a damaged chunk is skipped (with its byte offset in
  `Session.problems`) and reading goes on with the next intact chunk; a file cut off by a crash
  reads up to its last complete chunk. Malformed or unknown messages are reported there too,
  never dropped silently.
"""

from __future__ import annotations

import hashlib
import io
import json
import mmap
import struct
import threading
import time
import zlib
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import zstandard
from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import (
    Channel,
    Chunk,
    DataEnd,
    Footer,
    Message,
    Metadata,
    Schema,
    Statistics,
)
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.writer import CompressionType, Writer
from pydantic import BaseModel, ValidationError

from xrdt.data.schema import MESSAGE_TYPES, SessionMetadata, Stamped

FRAME_SCHEMA = "xrdt.Frame"
_FRAME_HEADER = struct.Struct("<ddIIi")


@dataclass
class Frame:
    """An image (H, W, C) or segmentation map (H, W) of uint8, with its two time stamps."""

    stamp: float
    receive_stamp: float
    data: np.ndarray

    def encode(self) -> bytes:
        a = np.ascontiguousarray(self.data, dtype=np.uint8)
        if a.ndim not in (2, 3):
            raise ValueError(f"frame data must be (H, W) or (H, W, C), got shape {a.shape}")
        c = 1 if a.ndim == 2 else a.shape[2]
        return (
            _FRAME_HEADER.pack(self.stamp, self.receive_stamp, a.shape[1], a.shape[0], c)
            + a.tobytes()
        )

    @staticmethod
    def decode(buf: bytes) -> Frame:
        if len(buf) < _FRAME_HEADER.size:
            raise ValueError("frame shorter than its header")
        stamp, rstamp, w, h, c = _FRAME_HEADER.unpack_from(buf)
        pix = np.frombuffer(buf, dtype=np.uint8, offset=_FRAME_HEADER.size)
        if pix.size != w * h * c:
            raise ValueError(f"frame of {w}x{h}x{c} has {pix.size} bytes of pixels")
        shape = (h, w) if c == 1 else (h, w, c)
        return Frame(stamp, rstamp, pix.reshape(shape).copy())


class SessionWriter:
    """Write a session: `with SessionWriter(path, meta) as w: w.write("/headset/pose", msg)`.

    chunk_size: bytes after which a chunk is closed; flush_interval: seconds after which an open
    chunk is closed and written to the file even if it is smaller (None: only by size). This
    bounds what a killed process loses to the last `flush_interval` seconds of messages (the
    data reaches the OS, not necessarily the disk: no fsync). The writer is thread-safe."""

    def __init__(
        self,
        path: str | Path,
        metadata: SessionMetadata,
        chunk_size: int = 1 << 16,
        flush_interval: float | None = 1.0,
    ):
        if flush_interval is not None and not (flush_interval > 0 and np.isfinite(flush_interval)):
            raise ValueError(
                f"flush_interval must be a positive number of seconds or None, got {flush_interval}"
            )
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = open(self.path, "wb")  # noqa: SIM115 - closed in close()
        self._writer = Writer(
            self._file,
            chunk_size=chunk_size,
            compression=CompressionType.ZSTD,
            enable_crcs=True,
            enable_data_crcs=True,  # covers the metadata record, which has no CRC of its own
        )
        self._writer.start(profile="xrdt", library="xrdt")
        self._writer.add_metadata("session", {k: str(v) for k, v in metadata.model_dump().items()})
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, tuple[int, str]] = {}
        self._seq = 0
        self._lock = threading.Lock()
        self._wake = threading.Condition(self._lock)
        self._opened: float | None = None  # monotonic time of the open chunk's first message
        self._closing = False
        self.flush_interval = flush_interval
        self.flushes = 0
        self._timer: threading.Thread | None = None
        if flush_interval is not None:
            self._timer = threading.Thread(target=self._flush_loop, daemon=True, name="mcap-flush")
            self._timer.start()

    def _flush_loop(self) -> None:
        """Close each chunk 0.9 · flush_interval after its first message: the 10% margin
        absorbs the gap to the next message and thread wake-up delays, so what a kill loses
        stays within flush_interval of data."""
        assert self.flush_interval is not None
        age = 0.9 * self.flush_interval
        with self._wake:
            while not self._closing:
                if self._opened is None:
                    self._wake.wait()
                    continue
                left = self._opened + age - time.monotonic()
                if left > 0:
                    self._wake.wait(left)
                    continue
                self._flush_locked()

    def _flush_locked(self) -> None:
        if self._opened is not None and not self._file.closed:
            self._writer.flush()
            self.flushes += 1
        self._opened = None

    def flush(self) -> None:
        """Close the open chunk and hand everything written so far to the OS (no fsync)."""
        with self._lock:
            self._flush_locked()

    def _channel(
        self,
        topic: str,
        schema_name: str,
        encoding: str,
        schema: Any,
        metadata: dict[str, str] | None = None,
        schema_encoding: str | None = None,
    ) -> int:
        """Channel id of a topic (and channel metadata: one topic may have several channels,
        e.g. one per sender); `schema` (bytes or a callable giving them) is only built when the
        schema is first registered."""
        key = topic if not metadata else f"{topic}\0{sorted(metadata.items())}"
        if key in self._channels:
            cid, name = self._channels[key]
            if name != schema_name:
                raise ValueError(f"topic {topic} carries {name}, not {schema_name}")
            return cid
        with self._lock:
            if schema_name not in self._schemas:
                enc = schema_encoding or ("jsonschema" if encoding == "json" else "")
                data = schema() if callable(schema) else schema
                self._schemas[schema_name] = self._writer.register_schema(schema_name, enc, data)
            cid = self._writer.register_channel(
                topic, encoding, self._schemas[schema_name], metadata=metadata or {}
            )
            self._channels[key] = (cid, schema_name)
            return cid

    def write_json(
        self,
        topic: str,
        schema_name: str,
        schema: Any,
        data: bytes,
        log_time: float,
        publish_time: float,
        metadata: dict[str, str] | None = None,
    ) -> None:
        """JSON bytes of any type on a `jsonschema` channel (`schema`: the JSON schema as bytes,
        or a callable giving them), logged at `log_time` (receive stamp, s) with the sender's
        `publish_time`; channel `metadata` (e.g. the sender) tells channels of one topic apart.
        Read back with `read_session(path, keep_raw=True)`."""
        cid = self._channel(topic, schema_name, "json", schema, metadata)
        self._add(cid, log_time, publish_time, data)

    def write_encoded(
        self,
        topic: str,
        schema_name: str,
        schema_encoding: str,
        schema: bytes,
        message_encoding: str,
        data: bytes,
        log_time: float,
        metadata: dict[str, str] | None = None,
    ) -> None:
        """A message in any MCAP encoding (e.g. Foxglove's protobuf schemas), as given."""
        cid = self._channel(topic, schema_name, message_encoding, schema, metadata, schema_encoding)
        self._add(cid, log_time, log_time, data)

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        """A named metadata record (string values)."""
        with self._lock:
            self._writer.add_metadata(name, data)

    def write(self, topic: str, msg: Stamped) -> None:
        """A structured message; logged at its receive stamp."""
        name = f"xrdt.{type(msg).__name__}"
        if name not in MESSAGE_TYPES:
            raise ValueError(f"{type(msg).__name__} is not a recordable message type")
        cid = self._channel(
            topic, name, "json", lambda: json.dumps(type(msg).model_json_schema()).encode()
        )
        self._add(cid, msg.receive_stamp, msg.stamp, msg.model_dump_json().encode())

    def write_frame(self, topic: str, frame: Frame) -> None:
        cid = self._channel(topic, FRAME_SCHEMA, "xrdt-frame", b"")
        self._add(cid, frame.receive_stamp, frame.stamp, frame.encode())

    def write_raw(self, topic: str, schema_name: str, stamp: float, data: bytes) -> None:
        """Low level: bytes on a JSON channel (for tests and tools that relay other senders)."""
        cid = self._channel(topic, schema_name, "json", b"{}")
        self._add(cid, stamp, stamp, data)

    def _add(self, cid: int, log_t: float, pub_t: float, data: bytes) -> None:
        if not np.isfinite(log_t) or log_t < 0:
            raise ValueError(f"receive_stamp must be >= 0 s to be an MCAP log time, got {log_t}")
        # MCAP times are unsigned: a sender clock before 0 is kept exactly in the payload and
        # clamped here.
        with self._lock:
            if self._file.closed:
                raise ValueError(f"session {self.path} is closed")
            self._writer.add_message(
                cid,
                log_time=round(log_t * 1e9),
                publish_time=max(0, round(pub_t * 1e9)) if np.isfinite(pub_t) else 0,
                data=data,
                sequence=self._seq,
            )
            if self._opened is None:
                self._opened = time.monotonic()
                self._wake.notify()
            self._seq += 1

    def close(self) -> None:
        with self._wake:
            self._closing = True
            self._wake.notify()
        if self._timer is not None:
            self._timer.join()
        with self._lock:
            if not self._file.closed:
                self._writer.finish()
                self._file.close()

    def __enter__(self) -> SessionWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


@dataclass
class RawMessage:
    """A message of a type outside the recording schema, as written (`keep_raw=True`): its
    topic, schema name, channel metadata, times (s) and sequence number, and its bytes."""

    topic: str
    schema: str
    channel: dict[str, str]
    log_time: float
    publish_time: float
    sequence: int
    data: bytes


@dataclass
class Session:
    """A read session: messages[topic] (in file order), frames[topic], metadata, problems;
    `raw` holds messages of other JSON types when read with keep_raw=True, and `extra` the
    metadata records other than the session's."""

    metadata: SessionMetadata | None
    # by topic; each list holds one schema type (HeadsetPose, EyeGaze, ...), so typed as Any
    messages: dict[str, list[Any]] = field(default_factory=lambda: defaultdict(list))
    frames: dict[str, list[Frame]] = field(default_factory=lambda: defaultdict(list))
    problems: list[str] = field(default_factory=list)
    truncated: bool = False
    raw: list[RawMessage] = field(default_factory=list)
    extra: dict[str, dict[str, str]] = field(default_factory=dict)
    keep_raw: bool = False

    def count(self) -> int:
        return (
            sum(len(v) for v in self.messages.values())
            + sum(len(v) for v in self.frames.values())
            + len(self.raw)
        )


MAGIC = b"\x89MCAP0\r\n"
_RECORD_HEAD = struct.Struct("<BQ")  # opcode, length
_CHUNK_HEAD = struct.Struct("<QQQII")  # start, end, uncompressed size, crc, compression length
# A chunk decompresses to at most this many times its compressed size (zstd's best ratio on
# repetitive JSON is far below), and never to more than this many bytes: a damaged size field
# must not allocate memory the data could not fill.
MAX_RATIO = 1024
MAX_CHUNK_BYTES = 1 << 31


def read_session(path: str | Path, keep_raw: bool = False) -> Session:
    """Read a session file; never raises for damaged content (see the module docstring).

    keep_raw: keep messages on JSON channels of types outside the recording schema (e.g. the
    twin hub's ROS messages) in `Session.raw` instead of reporting them as unknown.
    Raises FileNotFoundError for a missing file only. A file that is not MCAP at all gives an
    empty session whose problems say so."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"session file not found: {path}")
    session = Session(metadata=None, keep_raw=keep_raw)
    with open(path, "rb") as f:
        head = f.read(len(MAGIC))
        if head != MAGIC:
            what = "empty" if not head else "no MCAP magic bytes at its start"
            session.problems.append(f"{path.name} is not an MCAP file ({what})")
            return session
        with mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ) as buf:
            _McapScan(buf, session).run()
    return session


class _McapScan:
    """Top-level records of an MCAP file, framed here so that one damaged record costs only
    itself: mcap's StreamReader stops at the first error. Records are decoded by mcap."""

    def __init__(self, buf: mmap.mmap, session: Session) -> None:
        self.buf, self.s = buf, session
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}
        self.chunks_seen: dict[bytes, int] = {}  # digest of a chunk's body -> its byte offset
        self.chunked = False  # messages come in chunks: a top-level message is misplaced
        self.messages_seen = 0  # message records read, kept or not (for the summary's count)
        self._in_chunk = False

    def _channels_from_summary(self) -> None:
        """Schemas and channels from the summary section, where the footer points: a chunk
        that defined them may be damaged, and the later chunks' messages need them."""
        buf, n = self.buf, len(self.buf)
        foot = n - len(MAGIC) - _RECORD_HEAD.size - 20
        if foot < len(MAGIC) or buf[n - len(MAGIC) :] != MAGIC or buf[foot] != Opcode.FOOTER:
            return
        (start,) = struct.unpack_from("<Q", buf, foot + _RECORD_HEAD.size)
        if not len(MAGIC) <= start < foot:
            return
        try:
            reader = StreamReader(io.BytesIO(bytes(buf[start:foot])), skip_magic=True)
            for rec in reader.records:
                if isinstance(rec, Schema):
                    self.schemas.setdefault(rec.id, rec)
                elif isinstance(rec, Channel):
                    self.channels.setdefault(rec.id, rec)
        except Exception:  # a damaged summary: the data section's own records serve
            return

    def run(self) -> None:
        buf, n, s = self.buf, len(self.buf), self.s
        self._channels_from_summary()
        pos = len(MAGIC)
        chunk_failures = 0
        while pos < n:
            if n - pos < _RECORD_HEAD.size:
                self._cut(pos, "a record header")
                return
            opcode, length = _RECORD_HEAD.unpack_from(buf, pos)
            end = pos + _RECORD_HEAD.size + length
            if end > n:
                nxt = self._resync(pos + 1)
                if nxt is None:
                    self._cut(pos, f"a record of {length} bytes (opcode 0x{opcode:02x})")
                    return
                s.problems.append(
                    f"damaged record at byte {pos} (length {length} runs past the end of the "
                    f"file): skipped {nxt - pos} bytes to the next intact chunk at byte {nxt}"
                )
                pos = nxt
                continue
            body = buf[pos + _RECORD_HEAD.size : end]
            if opcode in (Opcode.DATA_END, Opcode.FOOTER):
                # Either ends the data; an intact chunk after it means this one is a damaged
                # record (one flipped opcode once ended a read with no problem and no message).
                nxt = self._resync(end)
                if nxt is not None:
                    chunk_failures += 1
                    name = "data end" if opcode == Opcode.DATA_END else "footer"
                    s.problems.append(
                        f"damaged record at byte {pos}: a {name} record (opcode 0x{opcode:02x}) "
                        f"with intact chunks after it; skipped {nxt - pos} bytes to the next "
                        f"chunk at byte {nxt}"
                    )
                    pos = nxt
                    continue
                if opcode == Opcode.DATA_END:
                    self._data_end(body, pos, chunk_failures)
                    self._summary(end)
                return  # the summary section repeats what the data section holds
            if opcode in _KNOWN_OPCODES and opcode != Opcode.CHUNK:
                self._plain(opcode, body, pos)
                pos = end
                continue
            why = (
                self._chunk(pos)
                if opcode == Opcode.CHUNK
                else f"unknown record opcode 0x{opcode:02x} (damaged?)"
            )
            if why is None:
                pos = end
                continue
            # A damaged record's own length cannot be trusted: go on at the next intact chunk.
            chunk_failures += 1
            nxt = self._resync(pos + 1)
            after = (
                f"skipped {nxt - pos} bytes to the next intact chunk"
                if nxt is not None
                else "no intact chunk follows, so the rest of the file is lost"
            )
            s.problems.append(
                f"damaged record at byte {pos}: {why}; its messages were skipped, {after}"
            )
            if nxt is None:
                s.truncated = True
                return
            pos = nxt
        if not s.truncated:
            s.truncated = True
            s.problems.append(
                f"file ends without its summary after {s.count()} messages (the writer did not "
                "finish); everything before it was read"
            )

    def _cut(self, pos: int, what: str) -> None:
        self.s.truncated = True
        self.s.problems.append(
            f"file ends inside {what} at byte {pos} after {self.s.count()} messages; "
            "everything before it was read"
        )

    def _resync(self, start: int) -> int | None:
        """Offset of the next intact chunk record at or after `start`, or None."""
        buf = self.buf
        p = buf.find(b"\x06", start)
        while p != -1:
            if self._chunk_header(p) is not None and self._decode_chunk(p) is not None:
                return p
            p = buf.find(b"\x06", p + 1)
        return None

    def _chunk_header(self, p: int) -> tuple[int, str] | None:
        """(length, compression) when a plausible chunk record starts at p."""
        buf, n = self.buf, len(self.buf)
        if n - p < _RECORD_HEAD.size + _CHUNK_HEAD.size:
            return None
        _, length = _RECORD_HEAD.unpack_from(buf, p)
        if p + _RECORD_HEAD.size + length > n:
            return None
        *_, clen = _CHUNK_HEAD.unpack_from(buf, p + _RECORD_HEAD.size)
        if clen > 8:
            return None
        q = p + _RECORD_HEAD.size + _CHUNK_HEAD.size
        comp = bytes(buf[q : q + clen])
        if comp not in (b"", b"zstd", b"lz4") or q + clen + 8 > n:
            return None
        (rlen,) = struct.unpack_from("<Q", buf, q + clen)
        if _CHUNK_HEAD.size + clen + 8 + rlen != length:
            return None
        return length, comp.decode()

    def _decode_chunk(self, pos: int) -> list | str:
        """The records of the chunk at `pos`, or a string saying why it is unusable."""
        head = self._chunk_header(pos)
        if head is None:
            return "malformed chunk header"
        length, _ = head
        body = self.buf[pos + _RECORD_HEAD.size : pos + _RECORD_HEAD.size + length]
        try:
            chunk = Chunk.read(ReadDataStream(io.BytesIO(body)))
            limit = min(MAX_CHUNK_BYTES, MAX_RATIO * len(chunk.data) + (1 << 16))
            if chunk.uncompressed_size > limit:
                return f"implausible uncompressed size {chunk.uncompressed_size}"
            if chunk.compression == "zstd":
                dctx = zstandard.ZstdDecompressor()
                with dctx.stream_reader(chunk.data) as r:
                    raw = r.read(chunk.uncompressed_size + 1)
            elif chunk.compression == "":
                raw = chunk.data
            else:
                return f"compression {chunk.compression!r} is not supported here"
            if len(raw) != chunk.uncompressed_size:
                return (
                    f"decompresses to {len(raw)} bytes, its header says {chunk.uncompressed_size}"
                )
            if chunk.uncompressed_crc != 0 and zlib.crc32(raw) != chunk.uncompressed_crc:
                return "CRC mismatch"
            plain = Chunk(
                compression="",
                data=raw,
                message_start_time=chunk.message_start_time,
                message_end_time=chunk.message_end_time,
                uncompressed_crc=chunk.uncompressed_crc,
                uncompressed_size=len(raw),
            )
            return breakup_chunk(plain, validate_crc=True)
        except Exception as exc:  # any damage: zstd, struct, mcap, unicode, memory, ...
            return f"{type(exc).__name__}: {exc}"

    def _chunk(self, pos: int) -> str | None:
        """Use the chunk at pos; None when intact, else why not."""
        records = self._decode_chunk(pos)
        if isinstance(records, str):
            return f"chunk {records}"
        self.chunked = True
        _, length = _RECORD_HEAD.unpack_from(self.buf, pos)
        key = hashlib.blake2b(
            self.buf[pos : pos + _RECORD_HEAD.size + length], digest_size=16
        ).digest()
        if key in self.chunks_seen:  # a copy: its messages are never returned twice
            self.s.problems.append(
                f"chunk at byte {pos} repeats the chunk at byte {self.chunks_seen[key]} byte "
                "for byte; its messages were read once"
            )
            return None
        self.chunks_seen[key] = pos
        self._in_chunk = True
        try:
            for rec in records:
                if isinstance(rec, Message):
                    self.messages_seen += 1
                self._use(rec)
        finally:
            self._in_chunk = False
        return None

    def _summary(self, start: int) -> None:
        """The summary section's statistics: fewer messages read than it counts is a problem
        (a record that hid messages), never a clean short read."""
        try:
            reader = StreamReader(io.BytesIO(bytes(self.buf[start:])), skip_magic=True)
            for rec in reader.records:
                if isinstance(rec, Statistics):
                    if rec.message_count > self.messages_seen:
                        self.s.problems.append(
                            f"the file's summary counts {rec.message_count} messages; "
                            f"{self.messages_seen} were found (the others were lost to damage)"
                        )
                    return
        except Exception:  # a damaged summary: the data section was read on its own
            return

    def _plain(self, opcode: int, body: bytes, pos: int) -> None:
        raw = _RECORD_HEAD.pack(opcode, len(body)) + bytes(body)
        try:
            rec = next(iter(StreamReader(io.BytesIO(raw), skip_magic=True).records))
        except Exception as exc:
            self.s.problems.append(
                f"damaged record (opcode 0x{opcode:02x}) at byte {pos}: "
                f"{type(exc).__name__}: {exc}; skipped"
            )
            return
        self._use(rec)

    def _data_end(self, body: bytes, pos: int, chunk_failures: int) -> None:
        """The data section's CRC covers records outside chunks (header, metadata), which have
        no CRC of their own: when it fails and no chunk did, one of those is damaged."""
        try:
            rec = DataEnd.read(ReadDataStream(io.BytesIO(bytes(body))))
        except Exception:
            return
        if rec.data_section_crc == 0:
            return
        if zlib.crc32(memoryview(self.buf)[:pos]) != rec.data_section_crc and not chunk_failures:
            if self.s.metadata is not None:
                self.s.metadata = None
                self.s.problems.append(
                    "the data section's CRC does not match though every chunk is intact: a "
                    "record outside the chunks is damaged, so the session metadata was discarded"
                )
            else:
                self.s.problems.append("the data section's CRC does not match")

    def _use(self, rec: Any) -> None:
        s = self.s
        if isinstance(rec, Schema):
            self.schemas[rec.id] = rec
        elif isinstance(rec, Channel):
            self.channels[rec.id] = rec
        elif isinstance(rec, Metadata) and rec.name == "session":
            try:
                meta: dict[str, Any] = dict(rec.metadata)
                if "synthetic" in meta:
                    meta["synthetic"] = meta["synthetic"] == "True"
                s.metadata = SessionMetadata.model_validate(meta)
            except ValidationError as exc:
                s.problems.append(f"malformed session metadata: {exc.errors()[0]['msg']}")
        elif isinstance(rec, Metadata):
            s.extra[rec.name] = dict(rec.metadata)
        elif isinstance(rec, Message):
            if self.chunked and not self._in_chunk:
                # This writer puts every message in a chunk: a top-level one is a damaged
                # record read as a message (a message index's flipped opcode once was).
                s.problems.append(
                    f"a message record outside the chunks (channel {rec.channel_id}, "
                    f"{rec.log_time / 1e9:.3f} s): damaged, skipped"
                )
                return
            _decode(rec, self.channels, self.schemas, s)
        elif isinstance(rec, Footer):
            pass


_KNOWN_OPCODES = {int(o) for o in Opcode}


def _decode(
    rec: Message, channels: dict[int, Channel], schemas: dict[int, Schema], s: Session
) -> None:
    ch = channels.get(rec.channel_id)
    t = rec.log_time / 1e9
    if ch is None:
        s.problems.append(f"message at {t:.3f} s on unknown channel {rec.channel_id}")
        return
    if ch.metadata.get("direction") == "view":
        return  # drawn for viewers (the hub's Foxglove channels), derived from the data
    schema = schemas.get(ch.schema_id)
    name = schema.name if schema is not None else ""
    if name == FRAME_SCHEMA:
        try:
            s.frames[ch.topic].append(Frame.decode(rec.data))
        except ValueError as exc:
            s.problems.append(f"malformed frame on {ch.topic} at {t:.3f} s: {exc}")
        return
    model: type[BaseModel] | None = MESSAGE_TYPES.get(name)
    if model is None and s.keep_raw and ch.message_encoding == "json":
        try:
            json.loads(rec.data)
        except ValueError as exc:
            s.problems.append(f"malformed JSON on {ch.topic} at {t:.3f} s: {exc}; kept out")
            return
        s.raw.append(
            RawMessage(
                ch.topic,
                name,
                dict(ch.metadata),
                t,
                rec.publish_time / 1e9,
                rec.sequence,
                bytes(rec.data),
            )
        )
        return
    if model is None:
        s.problems.append(f"unknown message type {name!r} on {ch.topic} at {t:.3f} s (kept out)")
        return
    try:
        s.messages[ch.topic].append(model.model_validate_json(rec.data))
    except ValidationError as exc:
        first = exc.errors()[0]
        loc = ".".join(str(p) for p in first["loc"]) or "message"
        s.problems.append(f"malformed {name} on {ch.topic} at {t:.3f} s: {loc}: {first['msg']}")
