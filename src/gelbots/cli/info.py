"""``gelbots info``: package version and the JAX devices a run would use."""

from __future__ import annotations

import typer

from gelbots.cli import app


@app.command(short_help="Version, JAX backend and devices.")
def info() -> None:
    """Print the gelbots version and the JAX backend and devices."""
    import jax

    import gelbots

    typer.echo(f"gelbots {gelbots.__version__}")
    typer.echo(f"jax {jax.__version__}, backend {jax.default_backend()}, devices {jax.devices()}")
