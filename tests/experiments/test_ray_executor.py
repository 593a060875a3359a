"""The Ray executor against a real `ray start --head` on loopback: the same rows as the local
process pool for the same seeds, and no socket on any address but loopback."""

import contextlib
import importlib.util
import ipaddress
import json
import os
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest
from sweep_helpers import _strip, small_sweep
from typer.testing import CliRunner

from xrdt.cli import app
from xrdt.experiments.executors import LocalExecutor
from xrdt.experiments.sweeps import run_sweep

if importlib.util.find_spec("ray") is None:
    pytest.skip("Ray is not installed (make test installs it)", allow_module_level=True)
# Ray is imported only inside the tests, after RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER is set: Ray reads
# it on import, and without it the driver would advertise the machine's routable address.
runner = CliRunner()


def _addr(field: str) -> tuple[ipaddress.IPv4Address | ipaddress.IPv6Address, int]:
    hexip, hexport = field.split(":")
    raw = bytes.fromhex(hexip)
    # /proc stores each 32-bit word in host (little-endian) order.
    raw = b"".join(raw[i : i + 4][::-1] for i in range(0, len(raw), 4))
    ip = ipaddress.ip_address(raw)
    if isinstance(ip, ipaddress.IPv6Address) and ip.ipv4_mapped:
        ip = ip.ipv4_mapped
    return ip, int(hexport, 16)


def _tcp_table() -> dict[str, tuple[str, str, str]]:
    """socket inode -> (local, remote, state) of every TCP socket of this machine."""
    out = {}
    for name in ("/proc/net/tcp", "/proc/net/tcp6"):
        for line in Path(name).read_text().splitlines()[1:]:
            f = line.split()
            (lip, lport), (rip, rport) = _addr(f[1]), _addr(f[2])
            out[f[9]] = (f"{lip}:{lport}", f"{rip}:{rport}", f[3])
    return out


def _session_pids(sid: int) -> list[int]:
    pids = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                stat = (d / "stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[3]) == sid:  # field 6: session id
                pids.append(int(d.name))
    return pids


def off_loopback(pids: list[int]) -> list[tuple[int, str, str, str]]:
    """(pid, local, remote, state) of every TCP socket of `pids` with an end off loopback."""
    table = _tcp_table()
    bad = []
    for pid in pids:
        try:
            fds = list(Path(f"/proc/{pid}/fd").iterdir())
        except OSError:
            continue
        for fd in fds:
            try:
                target = os.readlink(fd)
            except OSError:
                continue
            if target.startswith("socket:["):
                inode = target[8:-1]
                if inode in table:
                    local, remote, state = table[inode]
                    ends = [local.rsplit(":", 1)[0], remote.rsplit(":", 1)[0]]
                    # 0.0.0.0 / :: as a local end means listening on every interface.
                    if any(not ipaddress.ip_address(e).is_loopback for e in ends[:1]) or (
                        state != "0A" and not ipaddress.ip_address(ends[1]).is_loopback
                    ):
                        bad.append((pid, local, remote, state))
    return bad


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def ray_head(monkeypatch):
    """A Ray head on 127.0.0.1 with token authentication, stopped after the test."""
    if not Path("/proc/net/tcp").exists():
        pytest.skip("needs /proc/net/tcp to check that Ray listens on loopback only")
    ray_bin = Path(sys.executable).with_name("ray")
    token = secrets.token_hex(32)
    env = {
        **os.environ,
        # Ray's single-machine mode binds every server to loopback (experiments/executors.py).
        "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0",
        "RAY_AUTH_MODE": "token",
        "RAY_AUTH_TOKEN": token,
        "RAY_USAGE_STATS_ENABLED": "0",
    }
    for k in ("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "RAY_AUTH_MODE", "RAY_AUTH_TOKEN"):
        monkeypatch.setenv(k, env[k])
    port = _free_port()
    temp = tempfile.mkdtemp(prefix="xrdt-ray-", dir="/tmp")  # Ray's socket paths must be short
    head = subprocess.Popen(
        [
            str(ray_bin),
            "start",
            "--head",
            "--block",
            "--node-ip-address",
            "127.0.0.1",
            "--port",
            str(port),
            "--num-cpus",
            "2",
            "--include-dashboard",
            "false",
            "--disable-usage-stats",
            "--temp-dir",
            temp,
        ],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        start_new_session=True,
    )
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            with socket.socket() as s:
                if s.connect_ex(("127.0.0.1", port)) == 0:
                    break
            if head.poll() is not None:
                pytest.fail(f"ray start failed: {head.stdout.read().decode()[-2000:]}")
            time.sleep(0.2)
        else:
            pytest.fail("the Ray head did not listen within 60 s")
        yield f"127.0.0.1:{port}", head.pid
    finally:
        import ray

        if ray.is_initialized():
            ray.shutdown()
        os.killpg(head.pid, signal.SIGTERM)
        with contextlib.suppress(subprocess.TimeoutExpired):
            head.wait(timeout=5)
        with contextlib.suppress(ProcessLookupError):
            os.killpg(head.pid, signal.SIGKILL)  # every Ray process of this head, workers too
        head.wait(timeout=10)
        shutil.rmtree(temp, ignore_errors=True)


@pytest.mark.slow
def test_a_sweep_on_a_ray_head_matches_the_local_pool_and_stays_on_loopback(ray_head, tmp_path):
    address, session = ray_head
    cfg = small_sweep()
    local = run_sweep(cfg, tmp_path / "local", LocalExecutor(2))
    f = tmp_path / "sweep.json"
    f.write_text(json.dumps(cfg.model_dump(mode="json")))
    args = ["sweep", str(f), "--out", str(tmp_path / "ray"), "--executor", "ray"]
    r = runner.invoke(app, [*args, "--address", address])
    assert r.exit_code == 0, r.output
    assert "(ray)" in r.output
    # While the head and its workers still run: every socket of theirs, and of this driver.
    pids = [*_session_pids(session), os.getpid()]
    assert len(pids) > 3
    bad = off_loopback(pids)
    assert not bad, f"Ray sockets off loopback: {bad}"
    rows = json.loads((tmp_path / "ray" / "results.json").read_text())["trials"]
    assert _strip(rows) == _strip(local["rows"])


def test_an_unreachable_ray_address_is_a_clear_error(monkeypatch):
    monkeypatch.setenv("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")
    import ray

    from xrdt.experiments.executors import RayExecutor

    if ray.is_initialized():
        pytest.skip("a Ray driver is connected in this process already")
    with pytest.raises(ValueError, match="cannot reach a Ray cluster"):
        RayExecutor(address=f"127.0.0.1:{_free_port()}")
