"""``gelbots examples``: list the example scenario files that ship with the package, or copy
them into a directory (``--copy DIR``) to run and edit them."""

from __future__ import annotations

from importlib import resources
from pathlib import Path
from typing import Annotated

import typer

from gelbots.cli import app
from gelbots.errors import GelbotsInputError


def packaged_examples() -> dict[str, str]:
    """The packaged example files (``gelbots/examples/*.toml``), by file name, sorted.

    Returns
    -------
    dict of str to str
        File name -> file text.
    """
    folder = resources.files("gelbots") / "examples"
    files = (f for f in folder.iterdir() if f.is_file() and f.name.endswith(".toml"))
    return {f.name: f.read_text(encoding="utf-8") for f in sorted(files, key=lambda f: f.name)}


def photomasks() -> list:
    """The packaged photomask images of the light examples (``gelbots/examples/*.png``)."""
    folder = resources.files("gelbots") / "examples"
    return sorted((f for f in folder.iterdir() if f.name.endswith(".png")), key=lambda f: f.name)


def headline(text: str) -> str:
    """The first comment line of an example (its header, what it shows), without ``#``."""
    for line in text.splitlines():
        if line.startswith("#"):
            return line.lstrip("#").strip()
    return ""


@app.command(short_help="List the packaged example scenario files, or copy them.")
def examples(
    copy: Annotated[
        Path | None,
        typer.Option("--copy", metavar="DIR", help="Copy every example file into DIR."),
    ] = None,
    overwrite: Annotated[
        bool, typer.Option("--overwrite", help="With --copy: replace files already in DIR.")
    ] = False,
) -> None:
    """List the example scenario files (name and what each shows), or copy them (--copy DIR).

    Run a copied example with: gelbots run DIR/free_cube.toml (sweep files: gelbots sweep; design specs: gelbots design).
    """
    found = packaged_examples()
    if copy is None:
        width = max(map(len, found))
        for name, text in found.items():
            typer.echo(f"{name:<{width}}  {headline(text)}")
        typer.echo("copy them with: gelbots examples --copy DIR")
        return
    existing = sorted(name for name in found if (copy / name).exists())
    if existing and not overwrite:
        raise GelbotsInputError(
            f"--copy {copy}: {', '.join(existing)} already there (add --overwrite to replace)"
        )
    try:
        copy.mkdir(parents=True, exist_ok=True)
        for name, text in found.items():
            (copy / name).write_text(text, encoding="utf-8")
        for mask in photomasks():
            (copy / mask.name).write_bytes(mask.read_bytes())
    except OSError as error:
        raise GelbotsInputError(f"--copy {copy}: {error.strerror or error}") from None
    typer.echo(f"copied {len(found)} example files (and their photomasks) into {copy}")
