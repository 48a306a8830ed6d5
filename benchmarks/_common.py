"""Helpers shared by the benchmark scripts: the device to run on, the machine report and the
printed table."""

from __future__ import annotations

import os
import platform
import re
import sys

import jax


def select_device(name: str):
    """The first JAX device of a platform ("cpu" or "gpu"); exits with a message if absent."""
    try:
        return jax.devices(name)[0]
    except RuntimeError:
        sys.exit(
            f"no {name} device: install the gpu extra (pip install -e '.[gpu]') or use --device cpu"
        )


def machine_info(device) -> dict:
    """Device, CPU count, architecture, JAX version and 1-minute load average (JSON-ready)."""
    return {
        "device": str(device),
        "cpu_count": os.cpu_count(),
        "machine": platform.machine(),
        "jax": jax.__version__,
        "load_average_1min": os.getloadavg()[0],
    }


def print_table(columns, rows) -> None:
    """Print the 1-minute load average, a header, a rule and one line per row.

    Parameters
    ----------
    columns : sequence of (str, str)
        (title, format spec of its values), e.g. ``("ms/step", ">9.3f")``; the title takes
        the spec's alignment and width.
    rows : sequence of sequence
        The values of every row, one per column.
    """
    layout = [re.match(r"([<>^]?)(\d*)", spec).groups() for _, spec in columns]
    header = " ".join(
        f"{title:{align or '>'}{width}}"
        for (title, _), (align, width) in zip(columns, layout, strict=True)
    )
    print(f"load average (1 min): {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs")
    print(header)
    print("-" * len(header))
    for row in rows:
        print(" ".join(f"{v:{spec}}" for v, (_, spec) in zip(row, columns, strict=True)))
