"""Shared helper of the CLI tests: run ``gelbots`` in-process through :func:`gelbots.cli.main`."""

import sys

from gelbots.cli import main


def invoke_cli(monkeypatch, capsys, *argv):
    """Run ``gelbots <argv>``; return (exit code, stdout, stderr).

    A normal return is exit code 0; ``SystemExit`` gives its integer code (None is 0, any
    other payload 1).
    """
    monkeypatch.setattr(sys, "argv", ["gelbots", *argv])
    try:
        main()
        code = 0
    except SystemExit as exit_:
        code = exit_.code if isinstance(exit_.code, int) else (0 if exit_.code is None else 1)
    captured = capsys.readouterr()
    return code, captured.out, captured.err
