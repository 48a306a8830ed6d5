"""The ``gelbots`` command line. Each command lives in its own module of this package and is
registered on :data:`app`; :func:`main` turns typed input errors into one line and exit code 2."""

from __future__ import annotations

import sys

import typer

from gelbots.errors import GelbotsInputError

app = typer.Typer(
    name="gelbots",
    help="Simulate thermo-responsive polymer gels with force-sensitive loops and walking gel bots.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)


@app.callback()
def _root() -> None:
    """gelbots: gLSM simulations of pNIPAAm gels with loops, and gel bots that walk."""


def main() -> None:
    """Console-script entry point: bad input prints ``error: ...`` on one line and exits 2."""
    # Imported for its side effect: every command module registers itself on ``app``.
    from gelbots.cli import commands  # noqa: F401

    try:
        app()
    except GelbotsInputError as error:
        typer.echo(f"error: {error}", err=True)
        sys.exit(2)
