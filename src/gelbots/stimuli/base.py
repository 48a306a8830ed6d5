"""What every stimulus provides, and the environment the engine assembles from them.

A *stimulus* is an input that changes the gel from outside: temperature today; light,
chemical fuel and others later (report "future work"). The engine knows none of them by name.
It asks every stimulus of the world for its named per-element fields at time t (its
*environment*, e.g. ``{"temperature": T}`` with T of shape (Nx, Ny, Nz)) and hands that mapping
to the physics (:mod:`gelbots.forces`), which reads the fields it couples to by name. This is
the way jax-md hands ``kT`` through to an energy function.

A stimulus may also carry a per-element *state* with its own update, e.g. the fraction of
photo-switched chromophores of a light-responsive gel: :meth:`Stimulus.initial_state` gives it,
:meth:`Stimulus.advance` moves it over one time step (the engine calls it with the step's
environment and stores the result in :attr:`gelbots.engine.State.stimulus_state`), and
:meth:`Stimulus.fields` may expose it in the environment.

A stimulus whose state belongs to the whole world rather than to each gel (the solution box of
:mod:`gelbots.stimuli.chemistry`: one grid that all gels exchange with) sets
:attr:`Stimulus.shared`; its :meth:`Stimulus.initial_world_state` and
:meth:`Stimulus.advance_world` see the sites of every gel at once, its state is one tuple of
arrays (of its own shapes) in :attr:`gelbots.engine.State.stimulus_state`, and
:meth:`Stimulus.fields` receives that whole state for every gel.

Every stimulus is a frozen dataclass registered as a JAX pytree: its numbers are leaves, so
replacing a stimulus by one with other values between protocol steps does not recompile the
engine's compiled chunk.

Units: time in tau0, lengths in Delta0 (lab frame), temperatures in °C.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import ClassVar

import jax
import jax.numpy as jnp

from gelbots.errors import GelbotsInputError


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class ElementSite:
    """Where the elements of one gel are, for a stimulus to evaluate its fields there.

    Attributes
    ----------
    region_index : int array, shape (Nx, Ny, Nz)
        World region of every element (column of a per-region table).
    centroids : array, shape (3, Nx, Ny, Nz)
        Current element centres in the lab frame, Delta0 (their gradient is stopped: a field
        that depends on position does not add a force).
    cofactors : tuple of 3 arrays (3, Nx, Ny, Nz) or None
        Current mean face area vectors a_y x a_z, a_z x a_x, a_x x a_y of every element,
        Delta0^2 (gradient stopped), for fields that depend on the element's shape (light
        attenuation, :mod:`gelbots.stimuli.light`).
    element_mask : bool array, shape (Nx, Ny, Nz) or None
        Which elements hold gel.
    volumes : array, shape (Nx, Ny, Nz) or None
        Current element volumes, Delta0^3 (gradient stopped), for fields that depend on the
        polymer fraction phi = phi0 / volume (:mod:`gelbots.stimuli.chemistry`).
    gel_index : int
        Which gel of the world (static).
    """

    region_index: jax.Array
    centroids: jax.Array
    cofactors: tuple | None = None
    element_mask: jax.Array | None = None
    volumes: jax.Array | None = None
    gel_index: int = field(default=0, metadata={"static": True})


class Stimulus:
    """Base of every stimulus (subclasses are frozen pytree dataclasses).

    Subclasses implement :meth:`fields`; a stimulus with a per-element state also overrides
    :meth:`initial_state` and :meth:`advance`, one with a state of the whole world sets
    :attr:`shared` and overrides :meth:`initial_world_state` and :meth:`advance_world`.
    """

    #: The state is one tuple of arrays for the whole world, not one array per gel.
    shared: ClassVar[bool] = False
    #: Whether :func:`gelbots.run.lockstep.drive_together` may run the chunks of worlds with
    #: this stimulus as one vmapped batch. False for a stimulus stepped on its own clock: vmap
    #: turns that ``lax.cond`` into a select, so a batch would do the work at every step.
    lockstep_batches: ClassVar[bool] = True

    def fields(self, t, site: ElementSite, state) -> dict[str, jax.Array]:
        """Named per-element fields of this stimulus at time ``t``.

        Parameters
        ----------
        t : scalar
            Time, tau0 (may be traced).
        site : ElementSite
            The gel's elements.
        state : array or None
            This stimulus's per-element state of the gel (None for a stateless stimulus).

        Returns
        -------
        dict of str to array (Nx, Ny, Nz)
        """
        raise NotImplementedError

    def initial_state(self, site: ElementSite):
        """Per-element state of one gel at the start of a run (None: no state)."""
        del site
        return None

    def advance(self, state, t, dt, site: ElementSite):
        """The state after a step of ``dt`` ending at ``t`` (exact update; None: no state)."""
        del t, dt, site
        return state

    def initial_world_state(self, sites: tuple[ElementSite, ...], t) -> tuple:
        """The world state at the start of a run at time ``t`` (tau0), from the sites of every
        gel (shared only)."""
        raise NotImplementedError

    def advance_world(self, state: tuple, t, dt, sites: tuple[ElementSite, ...]) -> tuple:
        """The world state advanced to ``t``, the start of a step attempt of ``dt`` (0: the
        evaluation of a start state), with the gels at ``sites`` (shared only)."""
        raise NotImplementedError

    def world_step_due(self, state: tuple, t, dt) -> jax.Array:
        """Whether :meth:`advance_world` changes the world state at ``t``, the start of a step
        attempt of ``dt`` (shared only; bool scalar). The engine finds the gels' sites and
        calls it only then. Default: always."""
        del state, t, dt
        return jnp.asarray(True)

    def restart_world_state(self, state: tuple) -> tuple:
        """The world state as a new phase of a run starts (a protocol step switching what
        drives it): a state stepped at its own pace restarts that pace here (shared only).
        Default: unchanged."""
        return state


def gel_environment(
    stimuli: Mapping[str, Stimulus], t, site: ElementSite, states: Mapping
) -> dict[str, jax.Array]:
    """The environment of one gel: the fields of all stimuli, merged.

    Parameters
    ----------
    stimuli : mapping of str to Stimulus
        The world's stimuli by name.
    t : scalar
        Time, tau0.
    site : ElementSite
    states : mapping of str to array
        Per-element state of this gel for every stimulus that has one.

    Returns
    -------
    dict of str to array (Nx, Ny, Nz)

    Raises
    ------
    GelbotsInputError
        If two stimuli give a field of the same name.
    """
    environment: dict[str, jax.Array] = {}
    for name, stimulus in stimuli.items():
        for key, value in stimulus.fields(t, site, states.get(name)).items():
            if key in environment:
                raise GelbotsInputError(f"stimulus {name!r} sets field {key!r} a second time")
            environment[key] = value
    return environment


def initial_states(stimuli: Mapping[str, Stimulus], site: ElementSite) -> dict:
    """Per-element state of one gel for every per-gel stimulus that has one (name -> array)."""
    states = {}
    for name, stimulus in stimuli.items():
        if stimulus.shared:
            continue
        state = stimulus.initial_state(site)
        if state is not None:
            states[name] = state
    return states


def advance_states(stimuli: Mapping[str, Stimulus], states: Mapping, t, dt, site) -> dict:
    """Every per-gel stimulus state of one gel after a step of ``dt`` ending at ``t``."""
    return {name: stimuli[name].advance(state, t, dt, site) for name, state in states.items()}


def initial_world_states(stimuli: Mapping[str, Stimulus], sites: tuple, t) -> dict:
    """The state of every shared stimulus at the start of a run at ``t`` (name -> tuple of
    arrays)."""
    return {
        name: tuple(stimulus.initial_world_state(sites, t))
        for name, stimulus in stimuli.items()
        if stimulus.shared
    }


def world_steps_due(stimuli: Mapping[str, Stimulus], states: Mapping, t, dt) -> jax.Array:
    """Whether any shared stimulus state changes at ``t``, the start of a step of ``dt``."""
    due = [stimuli[name].world_step_due(state, t, dt) for name, state in states.items()]
    return jnp.any(jnp.stack(due)) if due else jnp.asarray(False)


def restart_world_states(stimuli: Mapping[str, Stimulus], states: Mapping) -> dict:
    """Every shared stimulus state as a new phase starts (:meth:`Stimulus.restart_world_state`)."""
    return {name: tuple(stimuli[name].restart_world_state(state)) for name, state in states.items()}


def advance_world_states(stimuli: Mapping[str, Stimulus], states: Mapping, t, dt, sites) -> dict:
    """Every shared stimulus state after a step of ``dt`` ending at ``t``."""
    return {
        name: tuple(stimuli[name].advance_world(state, t, dt, sites))
        for name, state in states.items()
    }


__all__ = [
    "ElementSite",
    "Stimulus",
    "advance_states",
    "advance_world_states",
    "restart_world_states",
    "world_steps_due",
    "gel_environment",
    "initial_states",
    "initial_world_states",
]
