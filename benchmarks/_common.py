"""Helpers shared by the benchmark scripts: the device to run on and the machine report."""

from __future__ import annotations

import os
import platform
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
