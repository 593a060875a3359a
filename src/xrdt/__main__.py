"""`python -m xrdt`: the `xrdt` command."""

from xrdt.cli import app

app()
