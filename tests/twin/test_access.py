"""Every port, every role: the hub's WebSocket, its HTTP paths and the Foxglove view, with
tokens and TLS. The access matrix (role × port × op) is measured here against a real hub, with
stock clients (websockets, urllib), compared with the rules the protocol documents, and
printed as a table. Also: one token per connection, bad URL tokens, tokens that expire while
connected, and Foxglove's classic subprotocol."""

from __future__ import annotations

import json
import ssl
import time
import urllib.error
import urllib.request

import pytest
from twin_helpers import goal_msg, odom_msg
from websockets.exceptions import ConnectionClosed, InvalidStatus

from xrdt.twin import auth
from xrdt.twin.clients.blocking import connect
from xrdt.twin.clients.live import free_port
from xrdt.twin.config import HubConfig
from xrdt.twin.hub import HubThread
from xrdt.twin.tls import self_signed

ROLES = ["viewer", "headset", "operator", "robot", "tracker", "none", "expired"]
POSE = {"pose": {"position": {"x": 1.0, "y": 0.0}, "orientation": {"w": 1.0}}}
#: op -> (how to try it, the roles the documented rules allow)
WS_OPS = {
    "subscribe /xrdt/state": ({"op": "subscribe", "topic": "/xrdt/state"},
                              {"viewer", "headset", "operator", "robot", "tracker"}),
    "publish /robot/odom": ({"op": "publish", "topic": "/robot/odom", "msg": odom_msg(0, 0)},
                            {"robot"}),
    "publish /headset/a/pose": ({"op": "publish", "topic": "/headset/a/pose", "msg": POSE},
                                {"headset"}),
    "publish /people/tracked": ({"op": "publish", "topic": "/people/tracked",
                                 "msg": {"people": []}}, {"tracker"}),
    "publish /xrdt/goal": ({"op": "publish", "topic": "/xrdt/goal", "msg": goal_msg(3, 0)},
                           {"operator"}),
    "call /xrdt/estop": ({"op": "call_service", "service": "/xrdt/estop",
                          "args": {"data": False}}, {"operator"}),
    "call /xrdt/clear_lost": ({"op": "call_service", "service": "/xrdt/clear_lost",
                               "args": {}}, {"operator"}),
    "call /rosapi/topics": ({"op": "call_service", "service": "/rosapi/topics"},
                            {"viewer", "headset", "operator", "robot", "tracker"}),
}  # fmt: skip
HTTP_PATHS = ["/status", "/world", "/schemas", "/"]
ANY_TOKEN = {"viewer", "headset", "operator", "robot", "tracker"}


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    folder = tmp_path_factory.mktemp("access")
    crt, key = self_signed(folder, hosts=["localhost", "127.0.0.1"])
    tokens = folder / "tokens.json"
    made = {r: auth.new_token(tokens, r) for r in auth.ROLES}
    made["expired"] = auth.new_token(tokens, "operator", "old", expires_in=1.0)
    made["none"] = ""
    fport = free_port()
    cfg = HubConfig(port=0, tick_process=False, tokens=str(tokens), tls_cert=str(crt),
                    tls_key=str(key), foxglove_port=fport, peds=0,
                    auth_timeout=2.0)  # fmt: skip
    ctx = ssl.create_default_context(cafile=str(crt))
    time.sleep(1.1)  # the expired token's hour has come
    with HubThread(cfg) as h:
        yield h, made, ctx, fport, tokens


def _ws_try(url: str, ctx, token: str, op: dict) -> str:
    """'yes' if the op was applied (no refusal, the connection open), else 'no'."""
    try:
        with connect(url + (f"/?token={token}" if token else ""), ssl=ctx, open_timeout=30) as ws:
            ws.send(json.dumps({"op": "set_level", "level": "error"}))
            ws.send(json.dumps({**op, "id": "x"}))
            ws.send(json.dumps({"op": "marker", "id": "end"}))  # an unknown op: one status
            t_end = time.monotonic() + 30
            while time.monotonic() < t_end:
                got = json.loads(ws.recv(timeout=30))
                if got.get("op") == "status" and got.get("id") == "x":
                    return "no"
                if got.get("op") == "service_response" and got.get("id") == "x":
                    return "yes" if got["result"] else "no"
                if got.get("op") == "status" and got.get("id") == "end":
                    return "yes"
            return "?"
    except (ConnectionClosed, InvalidStatus):
        return "no"


def _http_try(port: int, ctx, token: str, path: str) -> str:
    url = f"https://localhost:{port}{path}" + (f"?token={token}" if token else "")
    try:
        with urllib.request.urlopen(url, context=ctx, timeout=30) as r:
            return "yes" if r.status == 200 else "no"
    except urllib.error.HTTPError as exc:
        return "no" if exc.code == 401 else f"HTTP {exc.code}"


def _foxglove_try(fport: int, ctx, token: str, protocol: str = "foxglove.sdk.v1") -> str:
    url = f"wss://localhost:{fport}/" + (f"?token={token}" if token else "")
    try:
        with connect(url, ssl=ctx, subprotocols=[protocol], open_timeout=30) as ws:
            return "yes" if json.loads(ws.recv(timeout=30))["op"] == "serverInfo" else "no"
    except InvalidStatus:
        return "no"


def test_the_access_matrix(site):
    h, tok, ctx, fport, _ = site
    url = f"wss://localhost:{h.port}"
    cols = [*WS_OPS, *(f"HTTP {p}" for p in HTTP_PATHS), "Foxglove wss view"]
    got: dict[str, dict[str, str]] = {}
    for role in ROLES:
        t = tok[role]
        row = {name: _ws_try(url, ctx, t, op) for name, (op, _) in WS_OPS.items()}
        row |= {f"HTTP {p}": _http_try(h.port, ctx, t, p) for p in HTTP_PATHS}
        row["Foxglove wss view"] = _foxglove_try(fport, ctx, t)
        got[role] = row
    expect = {
        role: {
            **{n: "yes" if role in allowed else "no" for n, (_, allowed) in WS_OPS.items()},
            **{f"HTTP {p}": "yes" if role in ANY_TOKEN else "no" for p in HTTP_PATHS},
            "Foxglove wss view": "yes" if role in ANY_TOKEN else "no",
        }
        for role in ROLES
    }
    lines = ["| role | " + " | ".join(cols) + " |", "|---|" + "---|" * len(cols)]
    lines += [f"| {r} | " + " | ".join(got[r][c] for c in cols) + " |" for r in ROLES]
    print("\nAccess matrix (measured; yes = applied / served):\n" + "\n".join(lines))
    assert got == expect


def test_foxglove_takes_the_classic_subprotocol_and_sends_the_scene(site):
    _, tok, ctx, fport, _ = site
    url = f"wss://localhost:{fport}/?token={tok['viewer']}"
    with connect(url, ssl=ctx, subprotocols=["foxglove.websocket.v1"], open_timeout=30) as ws:
        assert ws.subprotocol == "foxglove.websocket.v1"
        assert json.loads(ws.recv(timeout=30))["op"] == "serverInfo"
        adv = json.loads(ws.recv(timeout=30))
        ids = {c["topic"]: c["id"] for c in adv["channels"]}
        assert "/xrdt/scene" in ids
        sub = [{"id": 0, "channelId": ids["/xrdt/scene"]}]
        ws.send(json.dumps({"op": "subscribe", "subscriptions": sub}))
        t_end = time.monotonic() + 10
        frame = None
        while time.monotonic() < t_end:
            f = ws.recv(timeout=30)
            if isinstance(f, bytes) and f[0] == 0x01:
                frame = f
                break
        print(f"\nFoxglove classic subprotocol: a scene message of {len(frame or b'')} bytes")
        assert frame is not None and len(frame) > 13
    with pytest.raises(InvalidStatus) as no_token:
        connect(f"wss://localhost:{fport}/", ssl=ctx, subprotocols=["foxglove.websocket.v1"])
    assert no_token.value.response.status_code == 401


def test_a_second_auth_closes_the_connection(site):
    h, tok, ctx, _, _ = site
    for second in (tok["operator"], "wrong"):
        with connect(f"wss://localhost:{h.port}", ssl=ctx) as ws:
            ws.send(json.dumps({"op": "auth", "token": tok["viewer"]}))
            ws.send(json.dumps({"op": "auth", "token": second}))
            with pytest.raises(ConnectionClosed) as closed:
                for _ in range(100):
                    ws.recv(timeout=30)
            assert closed.value.rcvd is not None and closed.value.rcvd.code == 1008
            assert "re-authentication is refused" in closed.value.rcvd.reason


def test_a_bad_token_in_the_url_closes_with_1008(site):
    h, tok, ctx, _, _ = site
    for bad in ("unknown", tok["expired"]):
        with connect(f"wss://localhost:{h.port}/?token={bad}", ssl=ctx) as ws:
            with pytest.raises(ConnectionClosed) as closed:
                ws.recv(timeout=30)
            assert closed.value.rcvd is not None and closed.value.rcvd.code == 1008
            print(f"\n?token={bad[:8]}...: closed {closed.value.rcvd.code} "
                  f"{closed.value.rcvd.reason!r}")  # fmt: skip


def test_a_token_that_expires_while_connected_is_closed_at_once(site):
    h, _, ctx, _, tokens = site
    short = auth.new_token(tokens, "viewer", "short", expires_in=1.5)
    with connect(f"wss://localhost:{h.port}/?token={short}", ssl=ctx) as ws:
        ws.send(json.dumps({"op": "subscribe", "topic": "/xrdt/state"}))
        t0 = time.monotonic()
        with pytest.raises(ConnectionClosed) as closed:
            for _ in range(1000):
                ws.recv(timeout=30)
        print(f"\nexpired token: closed {time.monotonic() - t0:.1f} s after subscribing")
        assert closed.value.rcvd is not None and closed.value.rcvd.code == 1008
        assert "expired" in closed.value.rcvd.reason
