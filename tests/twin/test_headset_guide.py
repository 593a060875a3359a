"""docs/headset.md's test path: a recorded headset replayed by examples/replay_as_headset.py (a
stock roslibpy client) into a hub with tokens reaches the twin at the recorded rates; the same
token cannot publish under another headset id."""

from __future__ import annotations

import json
import subprocess
import sys
import threading
import urllib.request
from pathlib import Path

import pytest
from twin_helpers import wait_for

from xrdt.twin import auth
from xrdt.twin.clients.sim_headset import run_sim_headsets
from xrdt.twin.config import HubConfig
from xrdt.twin.hub import HubThread

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = ROOT / "examples" / "replay_as_headset.py"


@pytest.fixture(scope="module")
def recording(tmp_path_factory) -> Path:
    rec = tmp_path_factory.mktemp("headset") / "hub.mcap"
    with HubThread(HubConfig(port=0, tick_process=False, insecure_local=True), record=rec) as h:
        th = threading.Thread(
            target=run_sim_headsets,
            args=(f"ws://127.0.0.1:{h.port}", "corridor", 0, None, 0),
            kwargs={"duration": 4.0},
            daemon=True,
        )
        th.start()
        th.join(60)
    return rec


def _status(port: int, token: str) -> dict:
    with urllib.request.urlopen(f"http://127.0.0.1:{port}/status?token={token}", timeout=5) as r:
        return json.loads(r.read())


def test_a_replayed_headset_reaches_the_twin_and_cannot_impersonate(recording, tmp_path):
    tokens = tmp_path / "tokens.json"
    tok = auth.new_token(tokens, "headset", "quest1", headset_id="quest1")
    cfg = HubConfig(port=0, tick_process=False, tokens=str(tokens))
    with HubThread(cfg) as h:
        url = f"ws://127.0.0.1:{h.port}"
        cmd = [sys.executable, str(SCRIPT), str(recording), "--url", url, "--token", tok,
               "--headset", "0", "--as", "quest1", "--duration", "3"]  # fmt: skip
        res = subprocess.run(cmd, capture_output=True, text=True, timeout=90, cwd=ROOT)
        assert res.returncode == 0, res.stderr[-2000:]
        print("\n" + res.stdout.strip())
        rates = {
            line.split(":")[0]: float(line.split("(")[1].split(" Hz")[0])
            for line in res.stdout.splitlines()
        }
        kinds = ("pose", "gaze", "keypoints", "segmentation", "camera_info")
        assert set(rates) == {f"/headset/quest1/{k}" for k in kinds}
        assert 8.0 < rates["/headset/quest1/pose"] < 12.0  # the sim headsets' 10 Hz
        st = _status(h.port, tok)
        assert st["messages"]["/headset/quest1/pose"] > 0
        assert st["auth"]["refused"] == {}
        wait_for(lambda: "quest1" in h.call(lambda: set(h.hub.state.arrivals)), 5, "quest1")
        # The same token, another id: refused, and nothing of quest2 reaches the twin.
        cmd[cmd.index("quest1")] = "quest2"
        cmd[-1] = "1"
        res = subprocess.run(cmd, capture_output=True, text=True, timeout=90, cwd=ROOT)
        st = _status(h.port, tok)
        assert st["auth"]["refused"].get("headset", 0) >= 5, st["auth"]
        assert "quest2" not in h.call(lambda: set(h.hub.state.arrivals))
        assert not any(k.startswith("/headset/quest2/") for k in st["messages"])


def test_the_guide_names_every_headset_stream_and_the_conversion():
    doc = (ROOT / "docs" / "headset.md").read_text()
    for topic in ("pose", "gaze", "keypoints", "segmentation", "camera_info"):
        assert f"`/headset/<id>/{topic}`" in doc
    assert "map = ( u.z, -u.x,  u.y )" in doc and "( -u.z, u.x, -u.y, u.w )" in doc
    assert "examples/replay_as_headset.py" in doc
