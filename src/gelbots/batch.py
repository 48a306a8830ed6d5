"""Many gels or bots of one shape at once: ``jax.vmap`` over worlds (docs/model.md §4.8 per member).

Members of a batch are :class:`~gelbots.lattice.World` objects that differ only in array
values: element material fields, stimulus values (temperature schedules with the same number of
switching times, the same kinds of spatial profiles),
clamped / wall components, reference positions. Everything static must be the same: grid
shapes, region names, the strand model flags of :func:`gelbots.forces.elastic_model` (e.g.
all members with loops or none) and the hook objects (``node_velocity``, ``project``,
``extra_energy``; build members from one template with :func:`member` to share them, or
build plates with equal :class:`gelbots.contact.Plates`: the plate hooks are cached). The plate
gap and friction are static parameters of the plate hooks, so members with other plates
cannot share a batch. Details and measurements: docs/batching.md.

The array leaves of the members are stacked along a new leading axis and every member runs
its own adaptive time stepping (explicit :func:`gelbots.engine.step`, or implicit
:func:`gelbots.implicit.step`) inside one vmapped ``while_loop``: members that reach their
target time (or fail) are held while the others go on, so the results equal the individual
runs to round-off. A failed member does not stop the batch; it is reported in
``BatchResult.failed``. :func:`simulate_batch` runs members from t = 0 to one ``t_end``;
:func:`run_chunks` advances members by one compiled chunk each, every member to its own target
(what :mod:`gelbots.run.lockstep` uses to batch whole scenario runs, protocols included).

Time in tau0, lengths in Delta0, temperatures in °C.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

from gelbots import engine, lattice
from gelbots import forces as frc
from gelbots import implicit as imp
from gelbots.errors import GelbotsInputError
from gelbots.lattice import World
from gelbots.physics.material import GelMaterial

DEFAULT_NUMERICS = engine.Numerics()


def member(template: World, materials: Sequence | None = None) -> World:
    """A batch member: the template with other materials (other stimuli: the template's
    ``with_schedule`` / ``with_stimulus``, whose values batch as well).

    Parameters
    ----------
    template : World
        Shape, constraints and hooks of every member.
    materials : sequence, optional
        Per gel, a sequence with one GelMaterial per local region of that gel (in the order
        of ``gel.region_names``), or one GelMaterial for all its regions. Default: unchanged.

    Returns
    -------
    World
    """
    world = template
    if materials is not None:
        if len(materials) != len(template.gels):
            raise GelbotsInputError(
                f"materials must have one entry per gel ({len(template.gels)}), "
                f"got {len(materials)}"
            )
        gels = []
        for gel, chosen in zip(template.gels, materials, strict=True):
            if isinstance(chosen, GelMaterial):
                chosen = (chosen,) * len(gel.region_names)
            chosen = tuple(chosen)
            if len(chosen) != len(gel.region_names):
                raise GelbotsInputError(
                    f"gel {gel.name!r} has regions {gel.region_names}: give one material each"
                )
            fields = lattice.element_fields(np.asarray(gel.region_id), chosen)
            gels.append(replace(gel, fields=fields, materials=chosen))
        world = replace(world, gels=tuple(gels))
    return world


def _dtype(leaf) -> np.dtype:
    """The dtype of an array leaf, or of a Python scalar as numpy stores it (no copy)."""
    return np.dtype(leaf.dtype) if hasattr(leaf, "dtype") else np.asarray(leaf).dtype


def batch_key(world: World) -> tuple:
    """What must be equal for two worlds to share a batch (hashable; see :func:`can_batch`).

    Parameters
    ----------
    world : World

    Returns
    -------
    tuple
        The strand model flags, grid shapes, region names, hook objects, and the shape and
        dtype of every array leaf.
    """
    leaves, _ = jax.tree_util.tree_flatten(world)
    return (
        frc.elastic_model(world),
        tuple(g.shape for g in world.gels),
        world.region_names,
        world.node_velocity,
        world.project,
        world.extra_energy,
        tuple((np.shape(a), _dtype(a)) for a in leaves),
    )


def can_batch(worlds: Sequence[World]) -> bool:
    """Whether the worlds can run as one batch (same static structure, see the module doc).

    Parameters
    ----------
    worlds : sequence of World

    Returns
    -------
    bool
    """
    if len(worlds) == 0:
        return False
    first = batch_key(worlds[0])
    return all(batch_key(w) == first for w in worlds[1:])


def stack_worlds(worlds: Sequence[World]) -> World:
    """One World whose array leaves carry a leading batch axis (static parts of the first).

    Parameters
    ----------
    worlds : sequence of World
        Members (:func:`can_batch` must hold).

    Returns
    -------
    World
        Leaves of shape (B, ...).
    """
    if not can_batch(worlds):
        raise GelbotsInputError(
            "these worlds cannot share a batch: grid shapes, region names, strand model "
            "flags, hooks and array shapes must all be equal"
        )
    return _stack(worlds, _stack_on_host)


def _stack_on_host(column):
    """One device array from host copies (world leaves are mostly numpy: one transfer)."""
    return jnp.asarray(np.stack([np.asarray(x) for x in column]))


def _stack(trees, stack=jnp.stack):
    """Same-structure pytrees as one, leaves stacked along a new leading axis (static parts
    of the first)."""
    _, treedef = jax.tree_util.tree_flatten(trees[0])
    columns = zip(*(jax.tree_util.tree_leaves(t) for t in trees), strict=True)
    return jax.tree_util.tree_unflatten(treedef, [stack(column) for column in columns])


@jax.jit
def _stack_states(states):
    return _stack(states)


@partial(jax.jit, static_argnums=1)
def _unstack_states(states, size: int):
    return [jax.tree_util.tree_map(lambda a, i=i: a[i], states) for i in range(size)]


@dataclass(frozen=True)
class BatchResult:
    """Final states of a batch.

    Attributes
    ----------
    states : State
        Leaves with a leading batch axis (B, ...).
    observables : list of dict
        :func:`gelbots.engine.observe` of every member at its final state.
    failed : ndarray of bool, shape (B,)
        Members whose time step fell below dt_min (their state is the last good one).
    """

    states: engine.State
    observables: list
    failed: np.ndarray

    def state(self, index: int) -> engine.State:
        """The final state of one member."""
        return jax.tree_util.tree_map(lambda a: a[index], self.states)


def _initial_state(world: World, config, template_state: engine.State, positions):
    """What :func:`gelbots.engine.init_state` gives (steady p_U, evaluated velocities)."""
    if world.project is not None:
        positions = tuple(world.project(positions))
    evaluation = engine.evaluate(
        world, config, positions, template_state, 0.0, template_state.t, mode="steady"
    )
    return replace(
        template_state,
        positions=positions,
        velocities=evaluation.velocities,
        p_u=evaluation.p_u,
        dt_stable=evaluation.dt_stable,
        status=jnp.where(evaluation.code == engine.OK, 0, 1).astype(jnp.int32),
        fail_reason=evaluation.code.astype(jnp.int32),
    )


def _member_chunk(world, config, options, state, t_end, max_steps):
    """Explicit attempts (``options`` None) or implicit ones, until t_end / failure."""

    def running(carry):
        i, s = carry
        return (i < max_steps) & (s.status == 0) & (s.t < t_end)

    def body(carry):
        i, s = carry
        if options is None:
            return i + 1, engine.step(world, config, s, t_end)
        return i + 1, imp.step(world, config, options, s, t_end)

    return jax.lax.while_loop(running, body, (0, state))[1]


@jax.jit
def _initial_states(worlds, config, template_state, positions):
    return jax.vmap(_initial_state, in_axes=(0, None, None, 0))(
        worlds, config, template_state, positions
    )


@jax.jit
def _batch_chunk(worlds, config, options, states, t_end, max_steps):
    return jax.vmap(_member_chunk, in_axes=(0, None, None, 0, 0, None))(
        worlds, config, options, states, t_end, max_steps
    )


#: :func:`gelbots.engine.observe` of every member in one call (device arrays, leading axis B).
_observe_batch = jax.jit(jax.vmap(engine.device_observables))


def _solver_options(numerics: engine.Numerics):
    """Traced implicit-solver settings, or None for the explicit step."""
    if numerics.integrator == "explicit":
        return None
    if numerics.integrator == "implicit":
        return imp.traced_options(imp.options_of(numerics))
    raise GelbotsInputError(
        f"numerics.integrator = {numerics.integrator!r}: choose explicit or implicit first"
    )


def run_chunks(
    worlds: World, states: Sequence[engine.State], t_ends: Sequence[float], numerics
) -> list[engine.State]:
    """One compiled chunk of step attempts for every member at once.

    Member k gets what ``integrators.run_chunk(world_k, states[k], t_ends[k], numerics)`` gives
    (the same attempts; values to round-off): up to ``numerics.chunk_steps`` attempts, fewer
    if it reaches its target or fails. The call returns when every member is done.

    Parameters
    ----------
    worlds : World
        :func:`stack_worlds` of the members' worlds, leaves (B, ...).
    states : sequence of B State
    t_ends : sequence of B float
        Target time of every member, tau0.
    numerics : Numerics
        Shared; ``integrator`` "explicit" or "implicit" (not "auto").

    Returns
    -------
    list of B State
    """
    options = _solver_options(numerics)
    stacked = _stack_states(list(states))
    t_end = jnp.asarray(t_ends, dtype=jnp.float64)
    config = engine.traced_numerics(numerics)
    done = _batch_chunk(worlds, config, options, stacked, t_end, numerics.chunk_steps)
    return _unstack_states(done, len(states))


def simulate_batch(
    world_template: World,
    parameters_batch,
    t_end: float,
    numerics: engine.Numerics = DEFAULT_NUMERICS,
    positions=None,
) -> BatchResult:
    """Run every member of a batch from t = 0 to ``t_end`` at once.

    Parameters
    ----------
    world_template : World
        Gives the static structure; its array values are not used.
    parameters_batch : sequence of World, or World
        The members (e.g. from :func:`member`), or their :func:`stack_worlds`.
    t_end : float
        Final time, tau0.
    numerics : Numerics
        Shared by all members; "explicit" or "implicit" ("auto" decides for the whole batch
        from the smallest stability estimate).
    positions : tuple of arrays (B, 3, Nx+1, Ny+1, Nz+1), optional
        Initial node positions per gel (default: the members' reference positions).

    Returns
    -------
    BatchResult
    """
    if not (0.0 < float(t_end) < math.inf):
        raise GelbotsInputError(f"t_end = {t_end!r} must be > 0 and finite")
    if isinstance(parameters_batch, World):
        worlds = parameters_batch
    else:
        members = list(parameters_batch)
        if not can_batch([world_template, *members]):
            raise GelbotsInputError("the members do not match the template (see can_batch)")
        worlds = _stack(members, _stack_on_host)
    size = int(jax.tree_util.tree_leaves(worlds)[0].shape[0])
    if positions is None:
        positions = tuple(g.reference_positions for g in worlds.gels)
    positions = tuple(jnp.asarray(x, dtype=jnp.float64) for x in positions)
    config = engine.traced_numerics(numerics)
    template_state = engine.init_state(world_template, numerics)
    states = _initial_states(worlds, config, template_state, positions)
    integrator = numerics.integrator
    if integrator == "auto":
        dt_stable = float(jnp.min(states.dt_stable))
        integrator = imp.choose_integrator(numerics, dt_stable, float(t_end))
    options = _solver_options(replace(numerics, integrator=integrator))
    t_end_array = jnp.full(size, float(t_end), dtype=jnp.float64)
    while bool(jnp.any((states.status == 0) & (states.t < t_end_array))):
        states = _batch_chunk(worlds, config, options, states, t_end_array, numerics.chunk_steps)
    observables = jax.device_get(_observe_batch(worlds, states))
    return BatchResult(
        states=states,
        observables=[jax.tree_util.tree_map(lambda a, i=i: a[i], observables) for i in range(size)],
        failed=np.asarray(states.status) != 0,
    )


__all__ = [
    "BatchResult",
    "batch_key",
    "can_batch",
    "member",
    "run_chunks",
    "simulate_batch",
    "stack_worlds",
]
