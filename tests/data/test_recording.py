import json

import numpy as np
import pytest
from pydantic import ValidationError

from xrdt.data.recording import Frame, SessionWriter, read_session
from xrdt.data.schema import (
    CameraIntrinsics,
    EyeGaze,
    HeadsetPose,
    Keypoints2D,
    PersonKeypoints,
    RobotOdometry,
    SessionMetadata,
)

META = SessionMetadata(session_id="s01", subject="p07", description="corridor walk")


def _pose(t: float) -> HeadsetPose:
    return HeadsetPose(stamp=t, receive_stamp=t + 0.01, x=t, y=0.5, z=1.7, yaw=0.1, pitch=0, roll=0)


def test_schema_round_trips_and_rejects_bad_input():
    msgs = [
        _pose(1.0),
        EyeGaze(stamp=1.0, receive_stamp=1.02, u=320.5, v=240.0, valid=False),
        CameraIntrinsics(
            stamp=0, receive_stamp=0, width=640, height=480, fx=500, fy=500, cx=320, cy=240
        ),
        Keypoints2D(
            stamp=1,
            receive_stamp=1,
            people=[PersonKeypoints(track_id=3, keypoints=[(1.0, 2.0)] * 17, scores=[0.9] * 17)],
        ),
        RobotOdometry(stamp=1, receive_stamp=1.001, x=1, y=2, yaw=0.3, v=0.5, omega=0.1),
    ]
    for m in msgs:
        assert type(m).model_validate_json(m.model_dump_json()) == m
    with pytest.raises(ValidationError, match="extra"):
        HeadsetPose(stamp=0, receive_stamp=0, x=0, y=0, z=0, yaw=0, pitch=0, roll=0, speed=1)
    with pytest.raises(ValidationError, match="finite"):
        EyeGaze(stamp=float("nan"), receive_stamp=0, u=0, v=0)
    with pytest.raises(ValidationError):
        PersonKeypoints(track_id=1, keypoints=[(0.0, 0.0)] * 16, scores=[1.0] * 16)


def test_mcap_write_read(tmp_path):
    path = tmp_path / "s.mcap"
    seg = np.random.default_rng(0).integers(0, 5, (48, 64), dtype=np.uint8)
    with SessionWriter(path, META) as w:
        for k in range(50):
            w.write("/headset/pose", _pose(0.1 * k))
            w.write(
                "/robot/odom", RobotOdometry(stamp=0.1 * k, receive_stamp=0.1 * k, x=k, y=0, yaw=0)
            )
        w.write_frame("/headset/segmentation", Frame(1.0, 1.01, seg))
    s = read_session(path)
    assert s.problems == [] and not s.truncated
    assert s.metadata == META
    assert len(s.messages["/headset/pose"]) == 50 and s.messages["/headset/pose"][7] == _pose(
        0.1 * 7
    )
    assert np.array_equal(s.frames["/headset/segmentation"][0].data, seg)


def test_truncated_file_reads_up_to_its_last_complete_chunk(tmp_path):
    path = tmp_path / "crash.mcap"
    rng = np.random.default_rng(1)
    with SessionWriter(path, META, chunk_size=4096) as w:
        for k in range(2000):
            w.write("/headset/pose", _pose(0.1 * k))
            if k % 100 == 0:
                w.write_frame(
                    "/headset/image",
                    Frame(0.1 * k, 0.1 * k, rng.integers(0, 255, (32, 32, 3), dtype=np.uint8)),
                )
    data = path.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * 0.6)])  # a crash mid-write: no summary, half a chunk
    s = read_session(cut)
    n = len(s.messages["/headset/pose"])
    assert s.truncated and any("file ends inside a record" in p for p in s.problems)
    assert 500 < n < 2000
    # What was read is the prefix, intact and in order.
    assert all(m == _pose(0.1 * k) for k, m in enumerate(s.messages["/headset/pose"]))


def test_malformed_and_unknown_messages_are_reported(tmp_path):
    path = tmp_path / "bad.mcap"
    with SessionWriter(path, META) as w:
        w.write("/headset/pose", _pose(0.0))
        w.write_raw(
            "/headset/pose2",
            "xrdt.HeadsetPose",
            0.1,
            b'{"stamp": 0.1, "receive_stamp": 0.1, "x": "far"}',
        )
        w.write_raw("/lidar", "vendor.PointCloud", 0.2, b"{}")
    s = read_session(path)
    assert len(s.messages["/headset/pose"]) == 1
    assert any("malformed xrdt.HeadsetPose on /headset/pose2" in p for p in s.problems)
    assert any("unknown message type 'vendor.PointCloud' on /lidar" in p for p in s.problems)
    with pytest.raises(FileNotFoundError):
        read_session(tmp_path / "missing.mcap")


def test_negative_receive_stamp_is_a_clear_error(tmp_path):
    with (
        SessionWriter(tmp_path / "n.mcap", META) as w,
        pytest.raises(ValueError, match="receive_stamp"),
    ):
        w.write(
            "/headset/pose",
            HeadsetPose(stamp=0, receive_stamp=-1.0, x=0, y=0, z=0, yaw=0, pitch=0, roll=0),
        )
    assert read_session(tmp_path / "n.mcap").problems == []  # the file written so far stays valid


# ------------------------------------------------------------------ damaged and killed files
def _session_bytes(tmp_path, n: int = 120, chunk_size: int = 600) -> tuple[bytes, list]:
    path = tmp_path / "src.mcap"
    poses = [_pose(0.1 * k) for k in range(n)]
    with SessionWriter(path, META, chunk_size=chunk_size, flush_interval=None) as w:
        for p in poses:
            w.write("/headset/pose", p)
    return path.read_bytes(), poses


def _chunk_offsets(data: bytes) -> list[int]:
    import struct

    offs, pos = [], 8
    while pos + 9 <= len(data):
        op, length = struct.unpack_from("<BQ", data, pos)
        if op == 0x06:
            offs.append(pos)
        if op == 0x0F:  # data end
            break
        pos += 9 + length
    return offs


def test_byte_flips_never_raise_and_never_return_unwritten_data(tmp_path):
    """Every other byte of a small multi-chunk file flipped in turn (headers, lengths, CRCs and
    compressed data alike): read_session never raises, every message it returns was written,
    and the metadata is the written one or none."""
    data, poses = _session_bytes(tmp_path, n=40, chunk_size=400)
    written = {p.model_dump_json() for p in poses}
    bad = tmp_path / "flip.mcap"
    variants = 0
    for i in range(0, len(data), 2):
        b = bytearray(data)
        b[i] ^= 0x5A
        bad.write_bytes(bytes(b))
        s = read_session(bad)
        variants += 1
        got = s.messages.get("/headset/pose", [])
        assert all(m.model_dump_json() in written for m in got), f"byte {i}: unwritten message"
        assert s.metadata in (None, META), f"byte {i}: metadata changed"
        if len(got) < len(poses):
            assert s.problems, f"byte {i}: messages lost without a problem reported"
    assert variants == (len(data) + 1) // 2 > 500


def test_a_flipped_byte_in_a_chunk_loses_that_chunk_only(tmp_path):
    data, poses = _session_bytes(tmp_path)
    chunks = _chunk_offsets(data)
    assert len(chunks) >= 5
    b = bytearray(data)
    b[chunks[2] + 75] ^= 0x01  # inside the compressed data of the third chunk (from +53)
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(b))
    s = read_session(bad)
    got = s.messages["/headset/pose"]
    assert any(f"damaged record at byte {chunks[2]}" in p for p in s.problems), s.problems
    assert 0 < len(poses) - len(got) < len(poses) // 3  # one chunk's worth
    assert got[-1] == poses[-1]  # later chunks were read
    assert [m for m in got if m not in poses] == []


def test_bogus_length_fields_do_not_allocate(tmp_path):
    import struct

    data, poses = _session_bytes(tmp_path)
    chunks = _chunk_offsets(data)
    bad = tmp_path / "len.mcap"
    b = bytearray(data)
    struct.pack_into("<I", b, chunks[1] + 9 + 28, 0xFFFFFFF0)  # compression string length
    struct.pack_into("<Q", b, chunks[3] + 9 + 16, 1 << 60)  # uncompressed size
    bad.write_bytes(bytes(b))
    s = read_session(bad)
    assert len(s.problems) >= 2 and s.messages["/headset/pose"][-1] == poses[-1]
    b = bytearray(data)
    struct.pack_into("<Q", b, chunks[1] + 1, 1 << 62)  # record length past the end of the file
    bad.write_bytes(bytes(b))
    s = read_session(bad)
    assert any("runs past the end" in p or "damaged record" in p for p in s.problems)
    assert s.messages["/headset/pose"][-1] == poses[-1]


def test_a_file_that_is_not_mcap_says_so(tmp_path):
    f = tmp_path / "notes.mcap"
    f.write_text("just some text, long enough to hold a header\n" * 3)
    s = read_session(f)
    assert s.count() == 0 and any("not an MCAP file" in p for p in s.problems)
    f.write_bytes(b"")
    assert any("not an MCAP file (empty)" in p for p in read_session(f).problems)


def test_sigkill_loses_at_most_one_second_of_data(tmp_path):
    """Writers at 30 messages/s killed with SIGKILL at several phases of the flush timer."""
    import signal
    import subprocess
    import sys
    import time

    kills = (2.3, 2.65, 3.0, 3.35)
    procs = []
    for i, _ in enumerate(kills):
        path = tmp_path / f"kill{i}.mcap"
        out = open(tmp_path / f"kill{i}.log", "w")  # noqa: SIM115 - closed below
        cmd = [sys.executable, "-m", "xrdt.data.paced_writer", str(path), "--flush-interval", "1"]
        p = subprocess.Popen(cmd, stdout=out)
        procs.append((p, path, out))
    t0 = time.monotonic()
    for (p, _, _), at in sorted(zip(procs, kills, strict=True), key=lambda x: x[1]):
        time.sleep(max(0.0, at + 1.0 - (time.monotonic() - t0)))  # ~1 s of interpreter start
        p.send_signal(signal.SIGKILL)
    losses = []
    for p, path, out in procs:
        p.wait(timeout=10)
        out.close()
        written = [float(x) for x in (tmp_path / f"{path.stem}.log").read_text().split()]
        assert len(written) > 30, "the writer did not get going"
        s = read_session(path)
        got = s.messages["/headset/pose"]
        assert s.truncated and got, s.problems
        # One more message may have been written but not yet printed when the kill came.
        losses.append(written[-1] + 1 / 30 - got[-1].stamp)
    assert max(losses) <= 1.0, losses


def _record_offsets(data: bytes) -> list[tuple[int, int, int]]:
    """(offset, opcode, length) of the data section's top-level records."""
    import struct

    out, pos = [], 8
    while pos + 9 <= len(data):
        op, length = struct.unpack_from("<BQ", data, pos)
        out.append((pos, op, length))
        if op == 0x0F:
            break
        pos += 9 + length
    return out


def test_a_chunk_whose_opcode_reads_as_a_footer_or_data_end_is_a_problem(tmp_path):
    """One flipped bit (a chunk's 0x06 to 0x02, a footer; or 0x0F, the data end) once ended the
    read with no problem and no message."""
    data, poses = _session_bytes(tmp_path)
    first = _chunk_offsets(data)[0]
    bad = tmp_path / "op.mcap"
    for op in (0x02, 0x0F):
        b = bytearray(data)
        b[first] = op
        bad.write_bytes(bytes(b))
        s = read_session(bad)
        got = s.messages.get("/headset/pose", [])
        assert s.problems and any(f"damaged record at byte {first}" in p for p in s.problems)
        assert 0 < len(got) < len(poses) and all(m in poses for m in got)


def test_a_message_index_read_as_a_message_is_not_returned(tmp_path):
    """A message index (0x07) whose opcode reads 0x05 (a message) once gave a made-up message
    on the raw path."""
    path = tmp_path / "raw.mcap"
    with SessionWriter(path, META, chunk_size=300, flush_interval=None) as w:
        for k in range(40):
            w.write_json("/xrdt/state", "xrdt_msgs/msg/TwinState", lambda: b"{}",
                         json.dumps({"k": k}).encode(), 1.0 + 0.1 * k, 1.0 + 0.1 * k)  # fmt: skip
    data = path.read_bytes()
    indexes = [pos for pos, op, _ in _record_offsets(data) if op == 0x07]
    assert indexes
    b = bytearray(data)
    b[indexes[0]] = 0x05
    bad = tmp_path / "idx.mcap"
    bad.write_bytes(bytes(b))
    s = read_session(bad, keep_raw=True)
    written = {json.dumps({"k": k}).encode() for k in range(40)}
    assert all(r.data in written for r in s.raw), "a message that was never written"
    assert len(s.raw) == 40
    assert any("outside the chunks" in p for p in s.problems), s.problems


def test_a_duplicated_chunk_returns_its_messages_once(tmp_path):
    data, poses = _session_bytes(tmp_path)
    recs = _record_offsets(data)
    pos, _, length = next(r for r in recs if r[1] == 0x06)
    chunk = data[pos : pos + 9 + length]
    dup = tmp_path / "dup.mcap"
    dup.write_bytes(data[: pos + 9 + length] + chunk + data[pos + 9 + length :])
    s = read_session(dup)
    got = s.messages["/headset/pose"]
    assert got == poses  # each once, in order
    assert any("repeats the chunk" in p for p in s.problems), s.problems
