"""The integrator of a chunk: forward Euler (:mod:`gelbots.engine`) or backward Euler
(:mod:`gelbots.implicit`), and the automatic choice between them.

``numerics.integrator`` is "explicit", "implicit" or "auto"; "auto" is resolved for each
observation interval by :func:`gelbots.implicit.choose_integrator` (the stability-limited
explicit step against the interval). This module sits above both integrators so that neither
imports the other's user: the import graph has no cycle.

Times in tau0.
"""

from __future__ import annotations

from dataclasses import replace

from gelbots import engine, implicit
from gelbots.engine import Numerics, State
from gelbots.lattice import World

#: Time stepping of :func:`run_chunk` when none is given.
DEFAULT_NUMERICS = Numerics()


def resolve_integrator(numerics: Numerics, state: State, scale: float) -> Numerics:
    """``numerics`` with ``integrator = "auto"`` replaced by the choice of
    :func:`gelbots.implicit.choose_integrator` for a requested time scale ``scale`` (tau0,
    e.g. the next observation interval); other integrators are returned unchanged."""
    if numerics.integrator != "auto":
        return numerics
    choice = implicit.choose_integrator(numerics, float(state.dt_stable), scale)
    return replace(numerics, integrator=choice)


def run_chunk(
    world: World, state: State, t_end: float, numerics: Numerics = DEFAULT_NUMERICS
) -> State:
    """Up to ``numerics.chunk_steps`` step attempts toward ``t_end`` in one compiled call.

    Forward Euler (:func:`gelbots.engine.explicit_chunk`) or, with ``numerics.integrator``
    "implicit" (or "auto" choosing it for the interval to ``t_end``), backward Euler
    (:func:`gelbots.implicit.run_chunk`). Stops early at ``t_end`` or on failure
    (``state.status == 1``).

    Parameters
    ----------
    world : World
    state : State
    t_end : float
        Target time in tau0.
    numerics : Numerics

    Returns
    -------
    State
    """
    numerics = resolve_integrator(numerics, state, float(t_end) - float(state.t))
    if numerics.integrator == "implicit":
        return implicit.run_chunk(world, state, t_end, numerics)
    return engine.explicit_chunk(world, state, t_end, numerics)


__all__ = ["DEFAULT_NUMERICS", "resolve_integrator", "run_chunk"]
