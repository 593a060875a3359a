"""docs/protocol.md is what the code generates, and its roslibpy headset example works."""

from __future__ import annotations

import json
import subprocess
import sys
import urllib.request
from pathlib import Path

from xrdt.twin.protocol_doc import render

ROOT = Path(__file__).parents[2]


def test_protocol_doc_is_up_to_date():
    doc = (ROOT / "docs" / "protocol.md").read_text()
    assert doc == render(), "regenerate: python -m xrdt.twin.protocol_doc > docs/protocol.md"


def test_the_roslibpy_headset_example_streams_to_the_hub(hub):
    script = ROOT / "examples" / "roslibpy_headset.py"
    done = subprocess.run(
        [sys.executable, str(script), "--port", str(hub.port), "--seconds", "2"],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert "plan: " in done.stdout
    status = json.loads(urllib.request.urlopen(f"http://127.0.0.1:{hub.port}/status").read())
    assert status["rates_hz"].get("/headset/quest1/pose", 0) > 0
