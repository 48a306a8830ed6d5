"""The ``gelbots`` command line. Each command lives in its own module of this package and is
registered on :data:`app`; :func:`main` is the one place where bad input becomes one line.

Every bad input ends the same way: one line ``error: ...`` on stderr and exit code 2, never
a traceback or a boxed panel. :func:`main` catches the three kinds of it: a typed input error
of the package (:class:`gelbots.errors.GelbotsInputError`), a command-line parse error of
click (unknown option or command, a value of the wrong type, a missing argument; an unknown
name gets a "did you mean ...?" suggestion) and an operating-system error (an output place
that cannot be created or written, a file that cannot be read).

The command modules import JAX and the engine only inside their command bodies, so that
``gelbots --help`` and ``gelbots CMD --help`` answer at once (tests/test_cli_front.py).
"""

from __future__ import annotations

import gc
import sys
from collections.abc import Sequence

import typer

try:  # recent typer versions ship their own copy of click
    from typer._click import exceptions as parse_errors
except ImportError:  # older ones run on click itself
    from click import exceptions as parse_errors

from gelbots.errors import GelbotsInputError, RunDirectoryNotEmpty, did_you_mean

#: Exit code of bad input (files, flags, output places, resume directories, sweeps).
INPUT_ERROR_EXIT_CODE = 2

app = typer.Typer(
    name="gelbots",
    help="Simulate thermo-responsive polymer gels with force-sensitive loops and walking gel bots.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,  # plain click help: paragraphs reflowed, ranges and choices listed
)


def _print_version(value: bool) -> None:
    if value:
        from gelbots import __version__

        typer.echo(f"gelbots {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: bool = typer.Option(
        False,
        "--version",
        callback=_print_version,
        is_eager=True,
        help="Print the gelbots version and exit.",
    ),
) -> None:
    """gelbots: gLSM simulations of pNIPAAm gels with loops, and gel bots that walk."""


def usage_message(error: parse_errors.UsageError) -> str:
    """One line for a click parse error: the command, the problem, a suggestion (click
    suggests close command names itself)."""
    command = error.ctx.command_path if error.ctx is not None else "gelbots"
    if isinstance(error, parse_errors.NoSuchOption):
        choices = error.possibilities or ()
        if error.ctx is not None:
            params = error.ctx.command.get_params(error.ctx)
            choices = [o for p in params for o in p.opts + p.secondary_opts]
        return f"{command}: unknown option {error.option_name}" + did_you_mean(
            error.option_name, choices
        )
    message = error.format_message()
    return f"{command}: {message[:1].lower()}{message[1:]}"


def os_message(error: OSError) -> str:
    """One line for an operating-system error: the path and the reason."""
    reason = error.strerror or type(error).__name__
    paths = [str(p) for p in (error.filename, error.filename2) if p is not None]
    return f"{' -> '.join(paths)}: {reason.lower()}" if paths else f"{reason.lower()}: {error}"


def _fail(message: str) -> None:
    typer.echo(f"error: {' '.join(message.split())}", err=True)
    sys.exit(INPUT_ERROR_EXIT_CODE)


def main(argv: Sequence[str] | None = None) -> None:
    """Console-script entry point; bad input prints ``error: ...`` on one line and exits 2.

    Parameters
    ----------
    argv : sequence of str, optional
        The arguments after ``gelbots`` (default: ``sys.argv[1:]``). Without it (the
        console script) the process ends after the command, and the heap is frozen first
        (:func:`gc.freeze`): the interpreter's last garbage collection then skips the
        objects of JAX and matplotlib, which saves about 0.4 s at every exit.
    """
    # Imported for its side effect: every command module registers itself on ``app``.
    from gelbots.cli import commands  # noqa: F401

    try:
        code = _run(argv)
    finally:
        if argv is None:
            gc.freeze()
    if isinstance(code, int) and code != 0:
        sys.exit(code)


def _run(argv: Sequence[str] | None):
    """The command's return value; bad input and interruptions end in :func:`_fail` or an
    exit code."""
    try:
        return app(args=argv, prog_name="gelbots", standalone_mode=False)
    except RunDirectoryNotEmpty as error:  # the API's "overwrite" in the CLI's words
        _fail(
            f"{error.path} is not empty; choose another --out, or add --overwrite to replace "
            "the previous run there"
        )
    except GelbotsInputError as error:
        _fail(str(error))
    except parse_errors.NoArgsIsHelpError as error:
        typer.echo(error.ctx.get_help())
        sys.exit(0)
    except parse_errors.UsageError as error:
        _fail(usage_message(error))
    except typer.TyperException as error:
        _fail(error.format_message())
    except typer.Abort:
        typer.echo("stopped: interrupted", err=True)
        sys.exit(130)
    except OSError as error:
        _fail(os_message(error))
