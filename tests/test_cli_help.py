"""Every option of every `xrdt` command says what it is and what it defaults to, in the help a
user reads (rendered, not only declared: rich markup once ate "[default: ...]")."""

from __future__ import annotations

import typer
from typer.testing import CliRunner

from xrdt.cli import app


def _commands(cmd, path=()):
    if hasattr(cmd, "commands"):
        for name, sub in cmd.commands.items():
            yield from _commands(sub, (*path, name))
    else:
        yield path, cmd


def test_every_option_has_a_description_and_a_default_in_the_help():
    runner = CliRunner()
    missing = []
    for path, cmd in _commands(typer.main.get_command(app)):
        shown = runner.invoke(app, [*path, "--help"], env={"COLUMNS": "1000", "NO_COLOR": "1"})
        assert shown.exit_code == 0, shown.output
        # The help is wrapped (at hyphens too), in a box where rich draws one: compare the
        # characters without white space or borders.
        text = "".join(shown.output.translate(str.maketrans("", "", "│╭╮╰╯─")).split())
        for p in cmd.params:
            if getattr(p, "param_type_name", "") != "option" or p.name == "help":
                continue
            h = " ".join((p.help or "").split())
            where = f"{' '.join(path)} {p.opts[0]}"
            if not h:
                missing.append(f"{where}: no description")
            elif "".join(h.split()) not in text:
                missing.append(f"{where}: help not shown as written: {h!r}")
            has_default = p.required or p.is_flag or p.default not in (None, (), [])
            if not has_default and "default" not in h.lower():
                missing.append(f"{where}: no default")
    assert not missing, "\n".join(missing)


def test_a_token_on_the_command_line_warns():
    res = CliRunner().invoke(
        app, ["sim-robot", "--url", "ws://127.0.0.1:9", "--token", "xrdt_x", "--duration", "0"]
    )
    assert "visible to other users" in " ".join((res.output + res.stderr).split())
    quiet = CliRunner().invoke(
        app, ["sim-robot", "--url", "ws://127.0.0.1:9", "--duration", "0"],
        env={"XRDT_TOKEN": "xrdt_x"},
    )  # fmt: skip
    assert "visible to other users" not in quiet.output + quiet.stderr
