"""docs/protocol.md is what the code generates (its example runs in test_hub_roslibpy.py)."""

from __future__ import annotations

from pathlib import Path

from xrdt.twin.protocol_doc import render

ROOT = Path(__file__).parents[2]


def test_protocol_doc_is_up_to_date():
    doc = (ROOT / "docs" / "protocol.md").read_text()
    assert doc == render(), "regenerate: python -m xrdt.twin.protocol_doc > docs/protocol.md"
