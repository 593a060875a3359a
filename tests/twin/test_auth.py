"""Roles, tokens and TLS: stock roslibpy over wss:// with a token, refused commands of each role,
headset impersonation, unknown and expired tokens, and 10^4 commands from clients without the
operator role of which none is applied."""

from __future__ import annotations

import json
import os
import ssl
import stat
import time
import urllib.error
import urllib.request
from pathlib import Path

import pytest
from twin_helpers import goal_msg, odom_msg, roslibpy, wait_for
from twin_helpers import ws_connect as connect
from typer.testing import CliRunner

from xrdt.cli import app
from xrdt.twin import auth
from xrdt.twin.config import HubConfig
from xrdt.twin.hub import HubThread
from xrdt.twin.tls import self_signed

runner = CliRunner()
POSE = {
    "header": {"frame_id": "map"},
    "pose": {"position": {"x": 1.0, "y": 0.0, "z": 1.6}, "orientation": {"w": 1.0}},
}


@pytest.fixture(scope="module")
def tls(tmp_path_factory) -> tuple[Path, Path]:
    return self_signed(tmp_path_factory.mktemp("tls"), hosts=["localhost", "127.0.0.1"])


@pytest.fixture(scope="module")
def secured(tmp_path_factory, tls):
    """A hub with tokens and TLS; yields (hub thread, token file, {role: token})."""
    folder = tmp_path_factory.mktemp("tokens")
    tokens = folder / "tokens.json"
    made = {r: auth.new_token(tokens, r) for r in auth.ROLES}
    made["headset_h1"] = auth.new_token(tokens, "headset", "quest-h1", headset_id="h1")
    crt, key = tls
    cfg = HubConfig(
        port=0,
        tick_process=False,
        tokens=str(tokens),
        tls_cert=str(crt),
        tls_key=str(key),
        rate_limit=1e6,
        role_rate_limit=1e6,  # the role and total budgets have their own test
        total_rate_limit=1e6,
        rate_burst=1e6,
        auth_timeout=1.0,
    )
    with HubThread(cfg) as h:
        h.viewer_token = made["viewer"]  # type: ignore[attr-defined]
        yield h, tokens, made


def _ctx(tls) -> ssl.SSLContext:
    return ssl.create_default_context(cafile=str(tls[0]))


def _status(h, tls, token: str | None = None) -> dict:
    url = f"https://localhost:{h.port}/status"
    token = token or h.viewer_token
    req = urllib.request.Request(url, headers={"Authorization": f"Bearer {token}"})
    with urllib.request.urlopen(req, context=_ctx(tls), timeout=5) as r:
        return json.loads(r.read())


def test_status_needs_a_token_when_the_hub_has_tokens(secured, tls):
    h, _, tok = secured
    url = f"https://localhost:{h.port}"
    with pytest.raises(urllib.error.HTTPError) as e:
        urllib.request.urlopen(url + "/status", context=_ctx(tls), timeout=5)
    assert e.value.code == 401
    with pytest.raises(urllib.error.HTTPError) as e:
        urllib.request.urlopen(url + "/status?token=nope", context=_ctx(tls), timeout=5)
    assert e.value.code == 401 and b"unknown token" in e.value.read()
    with urllib.request.urlopen(url + f"/status?token={tok['robot']}", context=_ctx(tls)) as r:
        assert json.loads(r.read())["auth"]["mode"] == "tokens"
    with urllib.request.urlopen(url + "/health", context=_ctx(tls), timeout=5) as r:
        assert json.loads(r.read())["ok"]


def _replies(ws, n: int, timeout: float = 5.0) -> list[dict]:
    out: list[dict] = []
    t_end = time.monotonic() + timeout
    while len(out) < n and time.monotonic() < t_end:
        try:
            op = json.loads(ws.recv(timeout=max(0.01, t_end - time.monotonic())))
        except TimeoutError:
            break
        if op.get("op") == "status":
            out.append(op)
    return out


def test_token_new_prints_the_token_and_stores_only_its_hash(tmp_path):
    f = tmp_path / "tokens.json"
    res = runner.invoke(app, ["token", "new", "--role", "operator", "--tokens", str(f)])
    assert res.exit_code == 0, res.output
    token = res.output.strip()
    assert len(token) >= 40
    # never read as an option on a command line (`--token -abc` once failed a CI run)
    assert token.startswith(auth.TOKEN_PREFIX) and not token.startswith("-")
    text = f.read_text()
    assert token not in text and auth.digest(token) in text
    assert stat.S_IMODE(os.stat(f).st_mode) == 0o600
    ident = auth.TokenStore(f).identify(token, time.time())
    assert ident.role == "operator" and ident.name == "operator-1"
    res = runner.invoke(app, ["token", "new", "--role", "admin", "--tokens", str(f)])
    assert res.exit_code == 2 and "unknown role 'admin'" in res.output
    res = runner.invoke(app, ["token", "list", "--tokens", str(f)])
    assert "operator-1" in res.output and token not in res.output
    assert runner.invoke(app, ["token", "revoke", "operator-1", "--tokens", str(f)]).exit_code == 0
    with pytest.raises(auth.AuthError, match="unknown token"):
        auth.TokenStore(f).identify(token, time.time())


def test_serve_without_tokens_says_how_to_authenticate(tmp_path):
    res = runner.invoke(app, ["serve", "--port", "0", "--duration", "0"])
    assert res.exit_code == 2
    assert "authenticates every client" in " ".join(res.output.split())
    res = runner.invoke(app, ["serve", "--insecure-local", "--host", "0.0.0.0", "--duration", "0"])
    assert res.exit_code == 2 and "loopback only" in " ".join(res.output.split())


def test_roslibpy_over_wss_with_a_token_and_a_refused_viewer_command(secured, tls, monkeypatch):
    h, _, tok = secured
    # Twisted (under roslibpy) verifies the hub's certificate against OpenSSL's default paths.
    monkeypatch.setenv("SSL_CERT_FILE", str(tls[0]))
    ros = roslibpy.Ros(host=f"wss://localhost:{h.port}/?token={tok['viewer']}")
    ros.run(timeout=15)
    try:
        states: list = []
        roslibpy.Topic(ros, "/xrdt/state", "xrdt_msgs/msg/TwinState").subscribe(states.append)
        wait_for(lambda: len(states) >= 3, 10, "TwinState over wss://")
        before = _status(h, tls)["auth"]["refused"].get("viewer", 0)
        goal = roslibpy.Topic(ros, "/xrdt/goal", "geometry_msgs/msg/PoseStamped")
        goal.publish(roslibpy.Message(goal_msg(5.0, 0.0)))
        svc = roslibpy.Service(ros, "/xrdt/estop", "std_srvs/srv/SetBool")
        answers: list = []
        svc.call(roslibpy.ServiceRequest({"data": True}), answers.append, answers.append)
        wait_for(lambda: answers, 5, "the estop call's answer")
        assert "role viewer may not call /xrdt/estop" in str(answers[0])
        wait_for(
            lambda: _status(h, tls)["auth"]["refused"].get("viewer", 0) >= before + 3,
            5,
            "the viewer's advertise, publish and service call to be refused",
        )
        st = _status(h, tls)
        assert not st["estop"]
        assert h.call(lambda: h.hub.state.goal) is None
        me = [c for c in st["clients"] if c["role"] == "viewer"]
        assert me and me[0]["refused"] >= 3
    finally:
        ros.close()


def test_a_client_that_does_not_trust_the_certificate_cannot_connect(secured):
    h, _, tok = secured
    from xrdt.twin.clients.blocking import connect as plain_connect

    with pytest.raises(ssl.SSLCertVerificationError):
        plain_connect(f"wss://localhost:{h.port}/?token={tok['viewer']}", open_timeout=5)


def _pose(ws, hid: str, op_id: str) -> None:
    ws.send(
        json.dumps({"op": "publish", "topic": f"/headset/{hid}/pose", "msg": POSE, "id": op_id})
    )


def test_a_headset_cannot_publish_as_another_headset(secured, tls):
    h, _, tok = secured
    url = f"wss://localhost:{h.port}"
    with connect(url, ssl=_ctx(tls)) as bound, connect(url, ssl=_ctx(tls)) as free:
        bound.send(json.dumps({"op": "auth", "token": tok["headset_h1"]}))
        _pose(bound, "h1", "ok")
        _pose(bound, "h2", "x")
        (r,) = _replies(bound, 1)
        assert r["id"] == "x" and "headset h1 may not publish as headset h2" in r["msg"]
        # A headset token without a bound id claims the first free id it publishes as.
        free.send(json.dumps({"op": "auth", "token": tok["headset"]}))
        _pose(free, "h1", "a")
        (r,) = _replies(free, 1)
        assert "already published by client" in r["msg"]
        _pose(free, "h3", "b")
        _pose(free, "h4", "c")
        (r,) = _replies(free, 1)
        assert r["id"] == "c" and "headset h3 may not publish as headset h4" in r["msg"]
    wait_for(lambda: "h1" in h.call(lambda: dict(h.hub.state.arrivals)), 5, "h1's pose")
    arrivals = h.call(lambda: set(h.hub.state.arrivals))
    assert "h2" not in arrivals and "h4" not in arrivals


@pytest.mark.parametrize("case", ["unknown", "expired", "none"])
def test_unknown_expired_and_missing_tokens_are_refused_and_closed(secured, tls, case):
    h, tokens, _ = secured
    failures = _status(h, tls)["auth"]["failures"]
    with connect(f"wss://localhost:{h.port}", ssl=_ctx(tls)) as ws:
        if case == "unknown":
            ws.send(json.dumps({"op": "auth", "token": "not-a-token"}))
            want = "auth: unknown token"
        elif case == "expired":
            short = auth.new_token(tokens, "operator", f"short-{time.time_ns()}", expires_in=0.2)
            time.sleep(0.3)
            ws.send(json.dumps({"op": "auth", "token": short}))
            want = "expired at"
        else:  # an op before any auth, then silence until the auth timeout
            ws.send(json.dumps({"op": "subscribe", "topic": "/xrdt/state", "id": "s"}))
            (r,) = _replies(ws, 1)
            assert "authenticate first" in r["msg"]
            want = "no auth op within"
        (r,) = _replies(ws, 1)
        assert want in r["msg"], r
        wait_for(lambda: ws.close_code is not None or _closed(ws), 5, "the hub to close")
        assert ws.close_code == 1008
    assert _status(h, tls)["auth"]["failures"] == failures + 1


def _closed(ws) -> bool:
    try:
        ws.recv(timeout=0.1)
    except TimeoutError:
        return False
    except Exception:
        return True
    return False


def _commands(topic_id: str) -> list[dict]:
    """Every kind of command a client might try, as rosbridge ops."""
    goal = goal_msg(5.0, 1.0)
    twist = {"linear": {"x": 1.0, "y": 0, "z": 0}, "angular": {"x": 0, "y": 0, "z": 0.5}}
    inner = json.dumps({"op": "publish", "topic": "/xrdt/goal", "msg": goal})
    return [
        {"op": "advertise", "topic": "/xrdt/goal", "type": "geometry_msgs/msg/PoseStamped"},
        {"op": "publish", "topic": "/xrdt/goal", "msg": goal},
        {"op": "call_service", "service": "/xrdt/estop", "args": {"data": True}},
        {"op": "call_service", "service": "/xrdt/estop", "args": {"data": False}},
        {"op": "publish", "topic": "/xrdt/strategy", "msg": {"data": "pass_left"}},
        {"op": "advertise", "topic": "/custom/cmd", "type": "geometry_msgs/msg/Twist"},
        {"op": "publish", "topic": "/custom/cmd", "msg": twist},
        {"op": "publish", "topic": "/robot/cmd_vel", "msg": twist},
        {"op": "fragment", "id": f"f{topic_id}", "data": inner, "num": 0, "total": 1},
    ]


def test_ten_thousand_commands_without_the_operator_role_apply_nothing(secured, tls):
    h, _, tok = secured
    url = f"wss://localhost:{h.port}"
    roles = ["viewer", "headset", "robot", "tracker", None]  # None: never authenticated
    per_role = 2000
    before = _status(h, tls)
    with connect(url, ssl=_ctx(tls)) as op_ws:  # the operator's own goal, to be kept
        op_ws.send(json.dumps({"op": "auth", "token": tok["operator"]}))
        op_ws.send(json.dumps({"op": "publish", "topic": "/xrdt/goal", "msg": goal_msg(2.0, 0.0)}))
        wait_for(lambda: h.call(lambda: h.hub.state.goal) is not None, 5, "the operator's goal")
    goal = h.call(lambda: h.hub.state.goal.copy())
    sent = 0
    for role in roles:
        with connect(url, ssl=_ctx(tls), max_size=None) as ws:
            if role is not None:
                ws.send(json.dumps({"op": "auth", "token": tok[role]}))
            if role == "robot":  # its own stream is allowed and is not a command
                ws.send(
                    json.dumps({"op": "publish", "topic": "/robot/odom", "msg": odom_msg(0, 0)})
                )
            cmds = _commands(str(role))
            got: list[dict] = []
            # In batches read back as they go: a client that never reads loses its oldest
            # replies (the hub keeps 1000 per client), which is not what is tested here.
            for start in range(0, per_role, 200):
                for i in range(start, start + 200):
                    ws.send(json.dumps(cmds[i % len(cmds)]))
                    sent += 1
                got += _replies(ws, 200, timeout=20)
            assert len(got) == per_role, (role, len(got))
            assert all("refused" in r["msg"] for r in got), [r["msg"] for r in got[:3]]
    assert sent == 10_000
    st = _status(h, tls)
    refused = sum(st["auth"]["refused"].values()) - sum(before["auth"]["refused"].values())
    print(
        f"\n{sent} commands from non-operator roles: {refused} refused, {sent - refused} accepted"
    )
    assert refused == sent
    assert not st["estop"]
    assert (h.call(lambda: h.hub.state.goal) == goal).all()
    assert st["bad_messages"] == before["bad_messages"]
