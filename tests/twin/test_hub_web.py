"""The hub's HTTP side for the web client: the built page and its assets, the world, and nothing
outside the built folder."""

from __future__ import annotations

import json
import socket
import urllib.error
import urllib.request

import pytest

from xrdt.twin.hub import WEB, web_file


def test_index_and_assets_are_served_and_nothing_else(hub):
    if not (WEB / "index.html").exists():
        pytest.fail(f"the web client is not built in {WEB}: run `make web` (part of `make test`)")
    base = f"http://127.0.0.1:{hub.port}"
    with urllib.request.urlopen(base + "/") as r:
        assert r.headers["Content-Type"].startswith("text/html")
        page = r.read().decode()
    assert "xrdt twin" in page
    asset = page.split('src="./', 1)[1].split('"', 1)[0]
    with urllib.request.urlopen(f"{base}/{asset}") as r:
        assert r.headers["Content-Type"] == "text/javascript" and len(r.read()) > 10_000
    # A path that climbs out of the folder, sent raw (urllib would normalise it).
    with socket.create_connection(("127.0.0.1", hub.port)) as s:
        s.sendall(b"GET /../../../pyproject.toml HTTP/1.1\r\nHost: x\r\n\r\n")
        head = s.recv(200)
    assert b" 404 " in head.split(b"\r\n")[0]
    assert web_file("/../hub.py").status_code == 404
    with pytest.raises(urllib.error.HTTPError) as e:
        urllib.request.urlopen(base + "/nothing.js")
    assert e.value.code == 404


def test_world_gives_the_planners_polygons(hub):
    with urllib.request.urlopen(f"http://127.0.0.1:{hub.port}/world") as r:
        w = json.loads(r.read())
    assert w["scenario"] == "corridor" and len(w["polygons"]) >= 2
    x0, y0, x1, y1 = w["bounds"]
    assert x1 - x0 > 10 and y1 > y0
