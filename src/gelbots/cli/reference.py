"""``gelbots reference``: print the scenario file reference
(:func:`gelbots.scenarios.reference.reference_markdown`)."""

from __future__ import annotations

import typer

from gelbots.cli import app


@app.command(short_help="Print every key of a scenario file (Markdown).")
def reference() -> None:
    """Print the scenario file reference (Markdown): every key, its type, default and rule."""
    from gelbots.scenarios.reference import reference_markdown

    typer.echo(reference_markdown(), nl=False)
