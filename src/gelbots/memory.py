"""Memory of a world, estimated from the shapes of its gels before anything is built.

A run holds, per gel of ``(Nx, Ny, Nz)`` elements on ``(Nx+1)(Ny+1)(Nz+1)`` nodes, the world's
arrays (reference positions, masks, per-element material fields), the state (positions,
velocities, p_U, stimulus states) and the temporaries of the compiled step (element
kinematics and stress response at the 8 corners of every element, node forces and drags).
The estimate is linear in both counts::

    bytes = BASE + elements * PER_ELEMENT + nodes * PER_NODE       (explicit)
          + nodes * 3 * 8 * IMPLICIT_VECTORS                        (implicit solver)

The implicit solver (:mod:`gelbots.implicit`) keeps ``2 krylov_dim + 1`` Krylov vectors of the
node state (3 float64 per node; ``krylov_dim = 40``) plus Newton iterates and the multigrid
levels (16 more): ``IMPLICIT_VECTORS = 97``. The coefficients give about 1.5 times the
growth of the peak resident memory measured for free cubes of 8³ to 40³ elements on CPU
(2.2 kB per element, nodes included; ``benchmarks/memory.py`` prints both).

:func:`memory_problem` compares the estimate with the memory the machine has available (Linux
``MemAvailable``) and with what can be represented at all (flat element indices are 32-bit
integers), so that a run too large for the machine is refused with one line before any array
is allocated.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence

#: Most elements of one gel: flat element indices (failure reports) are int32.
MAX_ELEMENTS = 2**31 - 1
#: Bytes of a run that do not scale with its size (the process, JAX, compiled programs).
BASE = 512 * 2**20
#: Bytes per element and per node of an explicit run (about 1.5 times the measured growth).
PER_ELEMENT = 3000
PER_NODE = 500
#: Node-state vectors of the implicit solver: 2 krylov_dim + 1 (krylov_dim = 40 of
#: gelbots.implicit.ImplicitOptions) and 16 for Newton iterates and the multigrid levels.
IMPLICIT_VECTORS = 2 * 40 + 1 + 16


def grid_counts(shape: Sequence[int]) -> tuple[int, int]:
    """(elements, nodes) of a grid of ``shape = (Nx, Ny, Nz)`` elements (exact integers)."""
    nx, ny, nz = (int(s) for s in shape)
    return nx * ny * nz, (nx + 1) * (ny + 1) * (nz + 1)


def estimate_bytes(shapes: Sequence[Sequence[int]], implicit: bool = False) -> int:
    """Estimated peak memory of a run of gels of ``shapes``, bytes.

    Parameters
    ----------
    shapes : sequence of (Nx, Ny, Nz)
        Element grid of every gel (its bounding grid: inactive elements count).
    implicit : bool
        Whether the implicit solver may be used (integrator "implicit" or "auto").

    Returns
    -------
    int
    """
    counts = [grid_counts(shape) for shape in shapes]
    elements = sum(e for e, _ in counts)
    nodes = sum(n for _, n in counts)
    total = BASE + elements * PER_ELEMENT + nodes * PER_NODE
    if implicit:
        total += nodes * 3 * 8 * IMPLICIT_VECTORS
    return total


def available_bytes() -> int | None:
    """Memory the machine has available for a new process, bytes (Linux ``MemAvailable``,
    else free physical pages); None where neither can be read."""
    try:
        with open("/proc/meminfo", encoding="ascii") as meminfo:
            for line in meminfo:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None


def format_bytes(count: float) -> str:
    """``1.5 GiB``-style text of a byte count."""
    if count < 1024:
        return f"{count:.0f} B"
    exponent = min(int(math.log(count, 1024)), 6)
    return (
        f"{count / 1024**exponent:.3g} {('B', 'KiB', 'MiB', 'GiB', 'TiB', 'PiB', 'EiB')[exponent]}"
    )


def memory_problem(
    shapes: Sequence[Sequence[int]],
    implicit: bool = False,
    available: int | None = None,
) -> str | None:
    """Why a run of gels of ``shapes`` cannot be built here, or None if it fits.

    Parameters
    ----------
    shapes : sequence of (Nx, Ny, Nz)
        Element grid of every gel.
    implicit : bool
        As for :func:`estimate_bytes`.
    available : int, optional
        Bytes available (default :func:`available_bytes`; no memory check where unknown).

    Returns
    -------
    str or None
        One line naming the grid and the estimate against the available memory.
    """
    for shape in shapes:
        elements, _ = grid_counts(shape)
        if elements > MAX_ELEMENTS:
            return (
                f"a gel of {'x'.join(str(int(s)) for s in shape)} = {elements:.3g} elements "
                f"cannot be represented (at most {MAX_ELEMENTS} elements per gel)"
            )
    need = estimate_bytes(shapes, implicit)
    have = available_bytes() if available is None else available
    if have is None or need <= have:
        return None
    elements = sum(grid_counts(s)[0] for s in shapes)
    solver = " with the implicit solver" if implicit else ""
    return (
        f"{elements} elements need about {format_bytes(need)} of memory{solver} (estimate), "
        f"but this machine has {format_bytes(have)} available; use fewer elements"
    )


__all__ = [
    "IMPLICIT_VECTORS",
    "MAX_ELEMENTS",
    "available_bytes",
    "estimate_bytes",
    "format_bytes",
    "grid_counts",
    "memory_problem",
]
