"""Bad arguments to the twin's commands: one clear error line and exit code 2, no traceback."""

from __future__ import annotations

import pytest
from typer.testing import CliRunner

from xrdt.cli import app
from xrdt.twin.clients.live import free_port

runner = CliRunner()


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["replay", "{missing}"], "session file not found"),
        (["replay", "{not_mcap}"], "not a readable xrdt hub recording"),
        (["live", "--method", "vanilla"], "--method must be ha-mppi or ha-mppi-xr"),
        (["sim-headset", "--person", "5", "--url", "{url}"], "--person 5: the trial has people"),
        (["sim-robot", "--url", "http://127.0.0.1:1"], "--url must start with ws://"),
        (["sim-robot", "--url", "{url}", "--wait", "0"], "cannot connect to the hub"),
        (["serve", "--config", "{bad_config}"], "port"),
        (["serve", "--tokens", "{missing}"], "not found; create one with"),
        (["serve", "--tokens", "{bad_tokens}"], "token file"),
        (["serve", "--insecure-local", "--tls", "bogus"], "the only value is 'self-signed'"),
        (
            ["serve", "--insecure-local", "--tls-cert", "{missing}", "--tls-key", "{missing}"],
            "TLS certificate file not found",
        ),
        (
            ["token", "new", "--role", "viewer", "--tokens", "{tokens}", "--expires-in", "5x"],
            "expected a number and s, m, h or d",
        ),
        (
            ["token", "new", "--role", "viewer", "--tokens", "{tokens}", "--headset-id", "q1"],
            "--headset-id binds headset tokens only",
        ),
        (["token", "revoke", "nobody", "--tokens", "{tokens}"], "has no token named 'nobody'"),
        (["robot-bridge", "--rosbridge", "http://robot:9090"], "--rosbridge must start with ws://"),
        (
            [
                "robot-bridge",
                "--rosbridge",
                "ws://127.0.0.1:1",
                "--cmd-type",
                "std_msgs/msg/String",
            ],
            "cmd_type",
        ),
        (["foxglove-render", "{not_mcap}"], "not a readable MCAP recording"),
        (["foxglove-render", "{missing}"], "recording not found"),
    ],
)
def test_bad_arguments_are_one_clear_error(tmp_path, args, needle):
    not_mcap = tmp_path / "x.mcap"
    not_mcap.write_text("hello")
    bad_config = tmp_path / "hub.yaml"
    bad_config.write_text("port: -1\n")
    bad_tokens = tmp_path / "bad_tokens.json"
    bad_tokens.write_text('{"tokens": [{"name": "x", "role": "admin"}]}')
    subs = {
        "{missing}": str(tmp_path / "nothing.mcap"),
        "{not_mcap}": str(not_mcap),
        "{url}": f"ws://127.0.0.1:{free_port()}",  # nothing listens there
        "{bad_config}": str(bad_config),
        "{bad_tokens}": str(bad_tokens),
        "{tokens}": str(tmp_path / "tokens.json"),
    }
    res = runner.invoke(app, [subs.get(a, a) for a in args])
    assert res.exit_code == 2, res.output
    assert needle in " ".join(res.output.split()), res.output
    assert "Traceback" not in res.output
