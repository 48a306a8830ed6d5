"""Relaxational gLSM dynamics: state, explicit step with adaptive dt, observables (docs/model.md §4.5-4.8).

Every node moves with the velocity (docs/model.md eq. 4.3)

    dr_a/dt = F_a / zeta_a,   zeta_a = Vbar_a / Lambda(phibar_a),   Lambda(phi) = Lambda0 (1-phi) phi^-3/2

with Vbar_a = sum_{m ∋ a} V(m)/8 (current dual volume) and phibar_a the mean phi of the active
elements containing a. Forward Euler advances r (docs/model.md §4.6); the per-step algorithm is that
of docs/model.md §4.8:

1. trial positions r + dt v (v cached from the last accepted state), then the ``project`` hook;
2. element kinematics, the stimulus fields at t + dt (:mod:`gelbots.stimuli`), p_U (steady, or the exact
   kinetic update at frozen lam_bar, docs/model.md §6.2), forces (:mod:`gelbots.forces`) plus
   -grad of the ``extra_energy`` hook;
3. node drag, velocities (the ``node_velocity`` hook or F/drag), constraints (fixed velocity
   components are zeroed: clamped nodes, frictionless walls; docs/model.md §5);
4. guards (docs/model.md §4.6, §6.9): if any active element has a non-finite volume, V <= 0,
   phi >= 0.99 or a present strand population at x >= 1 - 1e-9, or a node velocity is not
   finite, the trial is rejected and dt halved; otherwise it is accepted, and dt grows by
   ``growth`` (up to ``dt_max``) after ``grow_after`` accepted steps in a row. Below ``dt_min``
   the chunk stops and the run program (:mod:`gelbots.run.loop`) raises :class:`StepFailure`
   with the last good state (:func:`step_failure`). ``dt_min`` holds for accepted steps too:
   a step that the stability cap below would make shorter than ``dt_min`` fails the same way
   (code ``TOO_STIFF``) instead of crawling on at a vanishing dt; only the last step of an
   interval, which lands on its end, may be shorter.

With ``safety`` set, every step is also capped at ``safety`` times the stability estimate of
docs/model.md §4.6, dt_stable = min_a Vbar_a / (Lambda_a k_a),
k_a = sum_{m ∋ a} (c0 zeta_eff K_aa + |P_eff| + phi |dP_eff/dphi|), K_aa = 1/3.

Time in tau0 (Lambda0 = 1), lengths in Delta0, forces in (kT/v0) Delta0^2.

Importing this module turns off JAX's asynchronous dispatch on the CPU
(``jax_cpu_enable_async_dispatch``; it takes effect when no JAX computation has run yet): a run
reads its state after every compiled chunk (rest checks, observations), so dispatching the
chunk to another thread only adds a hand-off, and with two runs side by side (``gelbots walk``)
those threads compete for the cores (docs/performance.md: the main job 2 s faster, a lone run
of the loops bot 18 s instead of 23 s). GPU dispatch is not affected.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from functools import lru_cache, partial

import jax
import jax.numpy as jnp
import numpy as np

from gelbots import forces as frc
from gelbots import kinematics as kin
from gelbots.errors import GelbotsInputError, SimulationError
from gelbots.lattice import World
from gelbots.stimuli import base as stimulus_base

jax.config.update("jax_cpu_enable_async_dispatch", False)

P_U_MODES = ("steady", "kinetic")
FORCE_PATHS = ("analytic", "autodiff")
INTEGRATORS = ("explicit", "implicit", "auto")
PHI_LIMIT = 0.99

# Failure codes of a rejected trial step; TOO_STIFF: the stability cap itself is below dt_min.
OK, NON_FINITE, INVERTED, DENSE, OVERSTRETCHED, BAD_VELOCITY, NO_CONVERGENCE, TOO_STIFF = range(8)
REASONS = {
    NON_FINITE: "non-finite element volume or invariant (NaN)",
    INVERTED: "inverted element (V <= 0)",
    DENSE: f"polymer fraction phi >= {PHI_LIMIT}",
    OVERSTRETCHED: "strand fully extended (x >= 1 - 1e-9)",
    BAD_VELOCITY: "non-finite node velocity (NaN or inf force)",
    NO_CONVERGENCE: "implicit (Newton-Krylov) solve did not converge; at the worst node",
    TOO_STIFF: (
        "the stability estimate caps every step below dt_min (a very stiff or very mobile "
        'gel, e.g. numerics.mobility); use numerics.integrator = "implicit", a smaller '
        "dt_min, or check the parameters"
    ),
}


@dataclass(frozen=True)
class Numerics:
    """Time-stepping parameters (validated; only ``p_u_mode``, ``force_path`` and whether
    ``safety`` is None shape the compiled step, the values are traced).

    Parameters
    ----------
    dt : float
        Initial time step in tau0 (docs/model.md §11: 0.2; stable up to about 4 for c0 = 1e-3).
    dt_max, dt_min : float
        Bounds of the adaptive step; below ``dt_min`` the run fails.
    growth : float
        Factor by which dt grows after ``grow_after`` accepted steps in a row (> 1).
    grow_after : int
        Accepted steps between two growths.
    safety : float or None
        Cap every step at ``safety`` x the stability estimate of docs/model.md §4.6 (which is
        conservative); None disables the cap (rejections alone then control dt).
    p_u_mode : {"steady", "kinetic"}
        Unfolded fraction from report eq. 6 every step, or from report eq. 1 integrated with
        the exact update at frozen lam_bar (docs/model.md §6.2).
    k_r0 : float
        Zero-force rupture rate in 1/tau0 (kinetic mode).
    mobility : float
        Lambda0 of docs/model.md eq. 4.3 (1 defines tau0).
    chunk_steps : int
        Step attempts per compiled chunk (one host round trip per chunk).
    force_path : {"analytic", "autodiff"}
        Hand-written forces (fast) or -jax.grad of the energy (reference).
    integrator : {"explicit", "implicit", "auto"}
        Forward Euler (this module), backward Euler (:mod:`gelbots.implicit`), or the rule
        of :func:`gelbots.implicit.choose_integrator`, applied per observation interval by
        :func:`gelbots.integrators.run_chunk`.
    implicit : gelbots.implicit.ImplicitOptions or None
        Settings of the implicit integrator (None: its defaults).
    """

    dt: float = 0.5
    dt_max: float = 4.0
    dt_min: float = 1e-6
    growth: float = 1.25
    grow_after: int = 20
    safety: float | None = 1.0
    p_u_mode: str = "steady"
    k_r0: float = 1.0
    mobility: float = 1.0
    chunk_steps: int = 256
    force_path: str = "analytic"
    integrator: str = "explicit"
    implicit: object | None = None

    def __post_init__(self) -> None:
        checks = (
            ("dt", self.dt, 0.0 < self.dt < math.inf, "must be > 0 and finite"),
            ("dt_min", self.dt_min, 0.0 < self.dt_min <= self.dt, "must be in (0, dt]"),
            ("dt_max", self.dt_max, self.dt <= self.dt_max < math.inf, "must be >= dt, finite"),
            ("growth", self.growth, 1.0 <= self.growth < math.inf, "must be >= 1"),
            ("grow_after", self.grow_after, int(self.grow_after) >= 1, "must be >= 1"),
            ("k_r0", self.k_r0, 0.0 < self.k_r0 < math.inf, "must be > 0"),
            ("mobility", self.mobility, 0.0 < self.mobility < math.inf, "must be > 0"),
            ("chunk_steps", self.chunk_steps, int(self.chunk_steps) >= 1, "must be >= 1"),
        )
        for name, value, ok, rule in checks:
            if not ok:
                raise GelbotsInputError(f"numerics.{name} = {value!r} {rule}")
        if self.safety is not None and not (0.0 < self.safety < math.inf):
            raise GelbotsInputError(f"numerics.safety = {self.safety!r} must be > 0 or None")
        if self.p_u_mode not in P_U_MODES:
            raise GelbotsInputError(
                f"numerics.p_u_mode = {self.p_u_mode!r} is not one of {', '.join(P_U_MODES)}"
            )
        if self.force_path not in FORCE_PATHS:
            raise GelbotsInputError(
                f"numerics.force_path = {self.force_path!r} is not one of {', '.join(FORCE_PATHS)}"
            )
        if self.integrator not in INTEGRATORS:
            raise GelbotsInputError(
                f"numerics.integrator = {self.integrator!r} is not one of {', '.join(INTEGRATORS)}"
            )


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class _StepConfig:
    """Numerics as seen by the compiled step: values are traced (changing them does not
    recompile), only the code-shaping choices are static."""

    dt_max: jax.Array
    dt_min: jax.Array
    growth: jax.Array
    grow_after: jax.Array
    safety: jax.Array
    k_r0: jax.Array
    mobility: jax.Array
    p_u_mode: str = field(default="steady", metadata={"static": True})
    force_path: str = field(default="analytic", metadata={"static": True})
    capped: bool = field(default=True, metadata={"static": True})


def _step_config(numerics) -> _StepConfig:
    if isinstance(numerics, _StepConfig):
        return numerics
    return _step_config_of(numerics)


@lru_cache(maxsize=256)
def _step_config_of(numerics: Numerics) -> _StepConfig:
    """The :class:`_StepConfig` of one (hashable, frozen) Numerics, built once: a run asks for
    it at every compiled chunk. Its values are numpy scalars (read-only, so sharing them is
    safe); the compiled step sees them as traced float64 / int64 scalars."""

    def f64(value):
        return np.float64(value)

    return _StepConfig(
        dt_max=f64(numerics.dt_max),
        dt_min=f64(numerics.dt_min),
        growth=f64(numerics.growth),
        grow_after=np.int64(numerics.grow_after),
        safety=f64(1.0 if numerics.safety is None else numerics.safety),
        k_r0=f64(numerics.k_r0),
        mobility=f64(numerics.mobility),
        p_u_mode=numerics.p_u_mode,
        force_path=numerics.force_path,
        capped=numerics.safety is not None,
    )


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class State:
    """Immutable state of a run (a JAX pytree; tuples run over the world's gels).

    Attributes
    ----------
    t : scalar
        Time in tau0.
    dt : scalar
        Current (adaptive) time step in tau0.
    positions : tuple of arrays (3, Nx+1, Ny+1, Nz+1)
        Node positions in Delta0 (last accepted step: always a valid configuration).
    velocities : tuple of arrays (3, Nx+1, Ny+1, Nz+1)
        Node velocities at ``positions`` and ``t`` (Delta0/tau0): the next Euler increment.
    p_u : tuple of arrays (Nx, Ny, Nz)
        Unfolded fraction of the looped strands (0 without loops).
    stimulus_state : dict of str to tuple of arrays
        State of every stimulus that has one (:mod:`gelbots.stimuli.base`), by stimulus name:
        one array (Nx, Ny, Nz) per gel, or for a shared stimulus (the solution box of
        :mod:`gelbots.stimuli.chemistry`) its own tuple of arrays ({} when none has).
    dt_stable : scalar
        Stability estimate of docs/model.md §4.6 at ``positions`` (tau0).
    steps, rejections, streak : int scalars
        Accepted steps, rejected trial steps, accepted steps since the last dt change.
    status : int scalar
        0 running, 1 failed (dt fell below dt_min).
    fail_gel, fail_element, fail_reason : int scalars
        Gel, flat element index and reason code of the last rejected trial (-1 / 0: none).
    """

    t: jax.Array
    dt: jax.Array
    positions: tuple
    velocities: tuple
    p_u: tuple
    stimulus_state: dict
    dt_stable: jax.Array
    steps: jax.Array
    rejections: jax.Array
    streak: jax.Array
    status: jax.Array
    fail_gel: jax.Array
    fail_element: jax.Array
    fail_reason: jax.Array


class StepFailure(SimulationError):
    """The time step fell below dt_min (after rejected trials, or because the stability cap
    of accepted steps is below it): the run stopped at its last good state.

    Attributes
    ----------
    state : State
        Last good (accepted) state; save it as a checkpoint.
    gel : str
        Name of the gel of the offending element ("" when no element is to blame: a
        stability cap below dt_min).
    element : tuple of 3 int
        Its index (i, j, k) (empty without an offending element).
    position : tuple of 3 float
        Its centroid in the last good state (Delta0) (empty without an offending element).
    reason : str
        What the rejected trial step did to it.
    """

    def __init__(self, message: str, state, gel: str, element, position, reason: str):
        super().__init__(message)
        self.state = state
        self.gel = gel
        self.element = element
        self.position = position
        self.reason = reason


# ---------------------------------------------------------------------------------------------
# One evaluation: positions -> velocities, p_U, guards


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class _Evaluation:
    velocities: tuple
    p_u: tuple
    stimulus_state: dict
    dt_stable: jax.Array
    code: jax.Array
    fail_gel: jax.Array
    fail_element: jax.Array


def _unfolded_fraction(kinematics, gel, p_previous, dt, mode, numerics, model):
    lam_bar = kin.mean_stretch(jnp.where(gel.element_mask, kinematics.i1, 3.0))
    if mode == "steady":
        return frc.steady_unfolded_fraction(lam_bar, gel.fields, model)
    if mode == "kinetic":
        return frc.kinetic_unfolded_fraction(
            p_previous, lam_bar, dt, numerics.k_r0, gel.fields, model
        )
    return p_previous


def _element_codes(kinematics, response, gel):
    """Failure code of every element (0: fine), docs/model.md §4.6 guards."""
    volume = kinematics.volume
    finite = (
        jnp.isfinite(volume)
        & jnp.isfinite(kinematics.i1)
        & jnp.isfinite(response.stiffness)
        & jnp.isfinite(response.pressure)
    )
    code = jnp.where(
        ~finite,
        NON_FINITE,
        jnp.where(
            volume <= 0.0,
            INVERTED,
            jnp.where(
                response.phi >= PHI_LIMIT,
                DENSE,
                jnp.where(response.extension >= frc.EXTENSION_LIMIT, OVERSTRETCHED, OK),
            ),
        ),
    )
    return jnp.where(gel.element_mask, code, OK)


# Element failure codes are packed as index * _CODE_BASE + code for a single min-reduction.
_CODE_BASE = 8


def _first_bad_element(element_code):
    """(code, flat element index) of the first bad element of a gel ((OK, 0) if none).

    One plain min-reduction over index * 8 + code of the bad elements finds both (argmax, a
    variadic reduction, is slow on CPU).
    """
    flat = element_code.reshape(-1).astype(jnp.int64)
    index = jnp.arange(flat.size, dtype=jnp.int64)
    none = jnp.iinfo(jnp.int64).max
    first = jnp.min(jnp.where(flat > 0, index * _CODE_BASE + flat, none))
    bad = first < none
    code = jnp.where(bad, first % _CODE_BASE, OK)
    return code.astype(jnp.int32), jnp.where(bad, first // _CODE_BASE, 0).astype(jnp.int32)


def _stiffness_sum(response, gel, environment):
    """k per element for the stability estimate (docs/model.md §4.6)."""
    dpdphi = frc.pressure_derivative(response, gel, environment)
    k = (2.0 / 3.0) * response.stiffness + jnp.abs(response.pressure)
    return jnp.where(gel.element_mask, k + response.phi * jnp.abs(dpdphi), 0.0)


def element_site(world: World, g: int, positions) -> stimulus_base.ElementSite:
    """Where the elements of gel ``g`` are at ``positions`` (active nodes), for the stimuli."""
    frozen = jax.lax.stop_gradient(positions)
    kinematics = kin.element_kinematics(frozen)
    return stimulus_base.ElementSite(
        region_index=world.region_index[g],
        centroids=kin.element_centroids(frozen),
        cofactors=kinematics.cofactors,
        element_mask=world.gels[g].element_mask,
        volumes=kinematics.volume,
        gel_index=g,
    )


def _sites(world: World, positions) -> tuple:
    """:func:`element_site` of every gel at ``positions`` (all nodes; the active ones used)."""
    return tuple(
        element_site(world, g, frc.active_positions(x, gel))
        for g, (gel, x) in enumerate(zip(world.gels, positions, strict=True))
    )


def _split_states(world: World, stimulus_state) -> tuple[dict, dict]:
    """(per-gel states, shared world states) of :attr:`State.stimulus_state`."""
    per_gel = {n: s for n, s in stimulus_state.items() if not world.stimuli[n].shared}
    shared = {n: s for n, s in stimulus_state.items() if world.stimuli[n].shared}
    return per_gel, shared


def advance_shared_states(world: World, stimulus_state, positions, t, dt, active) -> dict:
    """:attr:`State.stimulus_state` with every shared stimulus state (the solution box of
    :mod:`gelbots.stimuli.chemistry`) advanced to ``t``, the start of a step attempt of ``dt``,
    with the gels at ``positions`` (those of the accepted state at ``t``; unchanged when
    ``active`` is False; ``dt`` is 0 at the engine's evaluation of a start state, as at a
    protocol step's switch, where a due shared state is stepped too).

    Called by both integrators before the attempt is evaluated, and only when due
    (:meth:`gelbots.stimuli.base.Stimulus.world_step_due`): the attempt reads the shared state
    as advanced, so a state's velocities are always those of the shared state it holds (a rest
    check right after a stimulus switch sees the switch's effect); a shared step depends on the
    accepted state only, so a rejected attempt keeps it and its retry reads it again; and the
    shared arrays pass through the accept/reject selection unchanged, uncopied.
    """
    per_gel, shared = _split_states(world, stimulus_state)
    if not shared:
        return dict(stimulus_state)
    due = active & stimulus_base.world_steps_due(world.stimuli, shared, t, dt)
    advanced = jax.lax.cond(
        due,  # the sites inside: found only at the shared steps
        lambda: stimulus_base.advance_world_states(
            world.stimuli, shared, t, dt, _sites(world, positions)
        ),
        lambda: shared,
    )
    return per_gel | advanced


def restart_shared_states(world: World, stimulus_state) -> dict:
    """:attr:`State.stimulus_state` with every shared stimulus state restarted for a new phase
    of the run (:meth:`gelbots.stimuli.base.Stimulus.restart_world_state`: the solution box
    is then stepped at the phase's start and its interval starts again from the shortest)."""
    per_gel, shared = _split_states(world, stimulus_state)
    return per_gel | stimulus_base.restart_world_states(world.stimuli, shared)


def gel_states(world: World, stimulus_state, g: int) -> dict:
    """The stimulus states gel ``g`` sees (name -> array, or the whole tuple of a shared
    stimulus) from :attr:`State.stimulus_state`."""
    per_gel, shared = _split_states(world, stimulus_state)
    return {name: states[g] for name, states in per_gel.items()} | shared


def _element_stage(world: World, numerics, mode, g, site, positions, previous, dt, t, model):
    """Step 1 of docs/model.md §4.8 for gel g: stimulus states and environment, p_U, failure
    codes, and what the node stage needs; ``previous`` = (p_U, per-gel stimulus states at
    the step start, shared stimulus states as at the step start)."""
    gel = world.gels[g]
    p_previous, states_previous, shared = previous
    x = frc.active_positions(positions, gel)
    states = stimulus_base.advance_states(world.stimuli, states_previous, t, dt, site)
    environment = stimulus_base.gel_environment(world.stimuli, t, site, states | shared)
    kinematics = kin.element_kinematics(x)
    p = _unfolded_fraction(kinematics, gel, p_previous, dt, mode, numerics, model)
    response = frc.element_response(kinematics, gel, p, environment, model)
    mask = gel.element_mask
    nodal = {
        "positions": x,
        "cofactors": kinematics.cofactors,
        "stiffness": response.stiffness,
        "pressure": response.pressure,
        "node_data": jnp.stack(
            [
                jnp.where(mask, response.volume, 0.0),
                jnp.where(mask, response.phi, 0.0),
                _stiffness_sum(response, gel, environment),
            ]
        ),
        "p_u": p,
        "environment": environment,
    }
    return nodal, (p, states), _element_codes(kinematics, response, gel)


def _node_stage(world: World, numerics, model, nodal, positions, t):
    """Steps 2-3 of docs/model.md §4.8: forces, drag, velocities, stability estimate, and whether
    each gel's velocities are finite (checked through their sum, which is not finite if any
    component is, or if they reach ~1e308, equally bad)."""
    forces = []
    for gel, n in zip(world.gels, nodal, strict=True):
        if numerics.force_path == "analytic":
            corners = frc.corner_forces(
                n["positions"], n["cofactors"], n["stiffness"], n["pressure"]
            )
            forces.append(kin.assemble_corners(corners))
        else:
            forces.append(
                frc.gel_forces_autodiff(n["positions"], gel, n["p_u"], n["environment"], model)
            )
    if world.extra_energy is not None:
        extra = jax.grad(world.extra_energy)(tuple(positions))
        forces = [f - e for f, e in zip(forces, extra, strict=True)]
    if world.external_forces is not None:
        forces = [f + e for f, e in zip(forces, world.external_forces, strict=True)]
    drags, active, stable = [], [], []
    contact_stiffness = getattr(world.extra_energy, "node_stiffness", None)
    extra_stiffness = (
        contact_stiffness(tuple(positions))
        if contact_stiffness is not None
        else (0.0,) * len(world.gels)
    )
    for gel, n, k_extra in zip(world.gels, nodal, extra_stiffness, strict=True):
        data = kin.assemble_uniform(n["node_data"])
        drag = frc.node_drag(gel, data[0], data[1], numerics.mobility)
        drags.append(drag)
        active.append(gel.node_mask)
        stiffness = data[2] + k_extra
        node_dt = jnp.where(gel.node_mask & (stiffness > 0.0), drag / stiffness, jnp.inf)
        stable.append(jnp.min(node_dt))
    if world.node_velocity is None:
        velocities = [f / d for f, d in zip(forces, drags, strict=True)]
    else:
        velocities, _ = world.node_velocity(
            tuple(positions), tuple(forces), tuple(drags), tuple(active), t
        )
    velocities = tuple(
        jnp.where(fixed | ~gel.node_mask, 0.0, v)
        for v, fixed, gel in zip(velocities, world.fixed, world.gels, strict=True)
    )
    node_bad = jnp.stack([~jnp.isfinite(jnp.sum(v)) for v in velocities])
    return velocities, jnp.min(jnp.stack(stable)), node_bad


def _evaluate(world: World, numerics: _StepConfig, mode: str, positions, previous, dt, t):
    """Velocities, p_U, stimulus states, stability estimate and guards at the given positions
    and time; ``previous`` = (p_U, stimulus states) at the start of the step (the shared
    ones are returned as they were: :func:`advance_shared_states` advances them before the
    step).

    The node stage runs only when every element passed its guards: a trial with a bad
    element is rejected whatever its velocities (they are then zero and dt_stable inf), and
    the stage's inputs are computed once rather than fused into every node sum. The first
    gel with a bad element, or else with a non-finite velocity (BAD_VELOCITY at element 0),
    is reported.
    """
    model = frc.elastic_model(world)
    p_previous, stimulus_previous = previous
    per_gel_previous, shared = _split_states(world, stimulus_previous)
    sites = _sites(world, positions)
    stages = [
        _element_stage(
            world,
            numerics,
            mode,
            g,
            sites[g],
            positions[g],
            (p_previous[g], {n: s[g] for n, s in per_gel_previous.items()}, shared),
            dt,
            t,
            model,
        )
        for g in range(len(world.gels))
    ]
    nodal = tuple(s[0] for s in stages)
    failures = [_first_bad_element(s[2]) for s in stages]
    elements_ok = jnp.all(jnp.stack([c == OK for c, _ in failures]))

    def nodes(operands):
        return _node_stage(world, numerics, model, *operands, t)

    def skip(operands):
        velocities = tuple(jnp.zeros_like(x) for x in operands[1])
        return velocities, jnp.asarray(jnp.inf), jnp.zeros(len(velocities), dtype=bool)

    velocities, stable, node_bad = jax.lax.cond(elements_ok, nodes, skip, (nodal, tuple(positions)))
    code, fail_gel, fail_element = jnp.int32(OK), jnp.int32(-1), jnp.int32(-1)
    for g in reversed(range(len(world.gels))):
        c, e = failures[g]
        c = jnp.where(c > 0, c, jnp.where(node_bad[g], BAD_VELOCITY, OK))
        bad = c > 0
        code = jnp.where(bad, c, code)
        fail_gel = jnp.where(bad, g, fail_gel)
        fail_element = jnp.where(bad, e, fail_element)
    return _Evaluation(
        velocities,
        tuple(s[1][0] for s in stages),
        {name: tuple(s[1][1][name] for s in stages) for name in per_gel_previous} | shared,
        stable,
        code,
        fail_gel.astype(jnp.int32),
        fail_element.astype(jnp.int32),
    )


def traced_numerics(numerics):
    """Numerics as the compiled step sees them (values traced, code-shaping choices static).

    Parameters
    ----------
    numerics : Numerics
        (an already traced one is returned as is)
    """
    return _step_config(numerics)


def evaluate(world: World, numerics, positions, start: State, dt, t, mode: str | None = None):
    """Steps 2-4 of docs/model.md §4.8 at given positions and time (jit-friendly; for other
    integrators, :mod:`gelbots.implicit`, and batched runs, :mod:`gelbots.batch`).

    Parameters
    ----------
    world : World
    numerics : Numerics or its traced form (:func:`traced_numerics`)
    positions : tuple of arrays (3, Nx+1, Ny+1, Nz+1)
        Node positions per gel, Delta0 (the ``project`` hook is not applied).
    start : State
        The state at the start of the step: its unfolded fraction (kinetic mode) and stimulus
        states are advanced over ``dt``.
    dt : scalar
        Step that leads to ``positions``, tau0 (kinetic p_U and stimulus-state updates).
    t : scalar
        Time of ``positions``, tau0 (stimulus fields).
    mode : {"steady", "kinetic"} or None
        p_U mode (default: that of ``numerics``).

    Returns
    -------
    evaluation
        With ``velocities`` (tuple of (3, Nx+1, Ny+1, Nz+1), Delta0/tau0, constraints and
        hooks applied), ``p_u`` (tuple of (Nx, Ny, Nz)), ``stimulus_state`` (name -> tuple
        of (Nx, Ny, Nz)), ``dt_stable`` (tau0), ``code``
        (failure code, 0 = fine; :data:`REASONS`), ``fail_gel``, ``fail_element``.
    """
    config = _step_config(numerics)
    mode = config.p_u_mode if mode is None else mode
    previous = (start.p_u, start.stimulus_state)
    return _evaluate(world, config, mode, positions, previous, dt, t)


# ---------------------------------------------------------------------------------------------
# State construction and the step


def init_state(
    world: World,
    numerics: Numerics = Numerics(),
    positions: Sequence | None = None,
    p_u: Sequence | None = None,
    t0: float = 0.0,
    stimulus_state: Mapping | None = None,
) -> State:
    """Initial state: positions (default: the reference), cached velocities, p_U and the
    stimulus states.

    Parameters
    ----------
    world : World
    numerics : Numerics
        Gives the initial dt and the p_U mode.
    positions : sequence of arrays (3, Nx+1, Ny+1, Nz+1), optional
        Node positions per gel (default: undeformed reference positions).
    p_u : sequence of arrays (Nx, Ny, Nz), optional
        Initial unfolded fraction per gel (kinetic mode; default: the steady state at the
        initial positions). Ignored in steady mode.
    t0 : float
        Initial time in tau0.
    stimulus_state : mapping of str to sequence of arrays (Nx, Ny, Nz), optional
        Per-element state of the stimuli that have one (default: their initial states at
        ``positions``, :meth:`gelbots.stimuli.base.Stimulus.initial_state`).

    Returns
    -------
    State

    Raises
    ------
    GelbotsInputError
        On positions, p_U or stimulus states of the wrong shape.
    StepFailure
        If the initial configuration already violates a guard (e.g. an inverted element).
    """
    gels = world.gels
    if positions is None:
        positions = [g.reference_positions for g in gels]
    positions = tuple(jnp.asarray(x, dtype=jnp.float64) for x in positions)
    _check_shapes("positions", positions, [np.shape(g.reference_positions) for g in gels])
    if p_u is None or numerics.p_u_mode == "steady":
        p_u = _steady_fraction(world, positions)
    else:
        p_u = tuple(jnp.asarray(p, dtype=jnp.float64) for p in p_u)
        _check_shapes("p_u", p_u, [g.shape for g in gels])
    if stimulus_state is None:
        stimulus_state = initial_stimulus_state(world, positions, t0)
    stimulus_state = {
        name: tuple(jnp.asarray(a, dtype=jnp.float64) for a in per_gel)
        for name, per_gel in stimulus_state.items()
    }
    for name, per_gel in _split_states(world, stimulus_state)[0].items():
        _check_shapes(f"stimulus_state[{name!r}]", per_gel, [g.shape for g in gels])
    t0 = jnp.asarray(float(t0), dtype=jnp.float64)
    # A zero-length step through the compiled chunk evaluates the initial state (velocities,
    # p_U, stability estimate, guards) without compiling a second program.
    blank = State(
        t=t0,
        dt=jnp.asarray(0.0, dtype=jnp.float64),
        positions=positions,
        velocities=tuple(jnp.zeros_like(x) for x in positions),
        p_u=p_u,
        stimulus_state=stimulus_state,
        dt_stable=jnp.asarray(jnp.inf, dtype=jnp.float64),
        steps=jnp.asarray(0, dtype=jnp.int64),
        rejections=jnp.asarray(0, dtype=jnp.int64),
        streak=jnp.asarray(0, dtype=jnp.int64),
        status=jnp.asarray(0, dtype=jnp.int32),
        fail_gel=jnp.asarray(-1, dtype=jnp.int32),
        fail_element=jnp.asarray(-1, dtype=jnp.int32),
        fail_reason=jnp.asarray(OK, dtype=jnp.int32),
    )
    evaluated = _run_chunk(world, _step_config(numerics), blank, t0 + 1.0, 1)
    if int(evaluated.status) != 0:
        raise step_failure(world, evaluated, "the initial configuration is invalid")
    return replace(
        evaluated,
        t=t0,
        dt=jnp.asarray(float(numerics.dt), dtype=jnp.float64),
        steps=blank.steps,
        streak=blank.streak,
    )


def initial_stimulus_state(world: World, positions, t0: float = 0.0) -> dict:
    """Initial state of every stimulus that has one, at ``positions`` and time ``t0`` (tau0).

    Returns
    -------
    dict of str to tuple of arrays
        By stimulus name: one array (Nx, Ny, Nz) per gel, or for a shared stimulus its own
        tuple of arrays ({} when no stimulus has a state).
    """
    sites = _sites(world, positions)
    per_gel = [stimulus_base.initial_states(world.stimuli, site) for site in sites]
    states = {name: tuple(states[name] for states in per_gel) for name in per_gel[0]}
    return states | stimulus_base.initial_world_states(world.stimuli, sites, t0)


@jax.jit
def _steady_fraction(world: World, positions) -> tuple:
    model = frc.elastic_model(world)
    return tuple(
        frc.steady_unfolded_fraction(
            kin.mean_stretch(jnp.where(g.element_mask, kin.first_invariant(x), 3.0)),
            g.fields,
            model,
        )
        for g, x in zip(world.gels, positions, strict=True)
    )


def _check_shapes(name, arrays, shapes) -> None:
    if len(arrays) != len(shapes):
        raise GelbotsInputError(f"{name} must have one array per gel ({len(shapes)})")
    for g, (a, s) in enumerate(zip(arrays, shapes, strict=True)):
        if tuple(a.shape) != tuple(s):
            raise GelbotsInputError(f"{name}[{g}] must have shape {tuple(s)}, got {a.shape}")


def step(world: World, numerics: Numerics, state: State, t_end) -> State:
    """One step attempt (pure, jit-friendly): accept or reject a forward Euler trial.

    Parameters
    ----------
    world : World
    numerics : Numerics
        (or its traced form used inside the compiled chunk)
    state : State
    t_end : scalar
        Do not step past this time (the last step lands on it exactly); at or after it, and
        after a failure, the state is returned unchanged.

    Returns
    -------
    State
    """
    numerics = _step_config(numerics)
    remaining = t_end - state.t
    active = (state.status == 0) & (remaining > 0.0)
    dt_cap = jnp.minimum(state.dt, numerics.dt_max)
    if numerics.capped:
        dt_cap = jnp.minimum(dt_cap, numerics.safety * state.dt_stable)
    landing = dt_cap >= remaining
    # dt_min holds for accepted steps too: a stability cap below it fails (code TOO_STIFF)
    too_stiff = jnp.asarray(False)
    if numerics.capped:
        too_stiff = ~landing & (numerics.safety * state.dt_stable < numerics.dt_min)
    dt_try = jnp.where(landing, remaining, dt_cap)
    t_try = jnp.where(landing, t_end, state.t + dt_try)
    state = replace(
        state,
        stimulus_state=advance_shared_states(
            world, state.stimulus_state, state.positions, state.t, dt_try, active
        ),
    )
    trial = tuple(x + dt_try * v for x, v in zip(state.positions, state.velocities, strict=True))
    if world.project is not None:
        trial = tuple(world.project(trial))
    previous = (state.p_u, state.stimulus_state)
    evaluation = _evaluate(world, numerics, numerics.p_u_mode, trial, previous, dt_try, t_try)
    ok = (evaluation.code == OK) & ~too_stiff
    reject = active & ~ok
    streak = state.streak + 1
    grow = streak >= numerics.grow_after
    dt_accepted = jnp.where(
        grow, jnp.minimum(state.dt * numerics.growth, numerics.dt_max), state.dt
    )
    dt_rejected = 0.5 * dt_try
    accepted = State(
        t=t_try,
        dt=dt_accepted,
        positions=trial,
        velocities=evaluation.velocities,
        p_u=evaluation.p_u,
        stimulus_state=evaluation.stimulus_state,
        dt_stable=evaluation.dt_stable,
        steps=state.steps + 1,
        rejections=state.rejections,
        streak=jnp.where(grow, 0, streak),
        status=state.status,
        fail_gel=state.fail_gel,
        fail_element=state.fail_element,
        fail_reason=state.fail_reason,
    )
    rejected = State(
        t=state.t,
        dt=dt_rejected,
        positions=state.positions,
        velocities=state.velocities,
        p_u=state.p_u,
        stimulus_state=state.stimulus_state,
        dt_stable=state.dt_stable,
        steps=state.steps,
        rejections=state.rejections + 1,
        streak=jnp.zeros_like(state.streak),
        status=jnp.where(too_stiff | (dt_rejected < numerics.dt_min), 1, state.status).astype(
            jnp.int32
        ),
        fail_gel=jnp.where(too_stiff, -1, evaluation.fail_gel).astype(jnp.int32),
        fail_element=jnp.where(too_stiff, -1, evaluation.fail_element).astype(jnp.int32),
        fail_reason=jnp.where(too_stiff, TOO_STIFF, evaluation.code).astype(jnp.int32),
    )
    accept = active & ~reject
    # big arrays: one select each (accepted trial or old state); scalars: rejected/accepted/old
    arrays = ("positions", "velocities", "p_u", "stimulus_state")
    new = {
        name: jax.tree_util.tree_map(
            partial(jnp.where, accept), getattr(accepted, name), getattr(state, name)
        )
        for name in arrays
    }
    for f in dataclasses.fields(State):
        if f.name not in arrays:
            old = getattr(state, f.name)
            value = jnp.where(reject, getattr(rejected, f.name), getattr(accepted, f.name))
            new[f.name] = jnp.where(active, value, old)
    return State(**new)


@jax.jit
def _run_chunk(world: World, numerics: _StepConfig, state: State, t_end, max_steps) -> State:
    def running(carry):
        i, s = carry
        return (i < max_steps) & (s.status == 0) & (s.t < t_end)

    def body(carry):
        i, s = carry
        return i + 1, step(world, numerics, s, t_end)

    return jax.lax.while_loop(running, body, (0, state))[1]


def explicit_chunk(
    world: World, state: State, t_end: float, numerics: Numerics = Numerics()
) -> State:
    """Up to ``numerics.chunk_steps`` forward-Euler attempts (:func:`step`) toward ``t_end`` in
    one compiled call; stops early at ``t_end`` or on failure (``state.status == 1``), no
    Python runs per step. (Runs choose their integrator through
    :func:`gelbots.integrators.run_chunk`.)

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
    t_end = jnp.asarray(float(t_end), dtype=jnp.float64)
    return _run_chunk(world, _step_config(numerics), state, t_end, numerics.chunk_steps)


# ---------------------------------------------------------------------------------------------
# Diagnostics


def environment(world: World, positions, t, stimulus_state) -> tuple:
    """The stimulus fields of every element of every gel (:mod:`gelbots.stimuli.base`).

    Parameters
    ----------
    world : World
    positions : tuple of arrays (3, Nx+1, Ny+1, Nz+1)
        Node positions, Delta0 (where position-dependent fields are evaluated).
    t : scalar
        Time in tau0.
    stimulus_state : dict of str to tuple of arrays
        :attr:`State.stimulus_state`.

    Returns
    -------
    tuple of dict
        Per gel, field name -> array (Nx, Ny, Nz) (e.g. ``"temperature"`` in °C).
    """
    return tuple(
        stimulus_base.gel_environment(world.stimuli, t, site, gel_states(world, stimulus_state, g))
        for g, site in enumerate(_sites(world, positions))
    )


def total_free_energy(world: World, state: State):
    """Free energy of the world, sum of U_m (docs/model.md §4.3) plus the ``extra_energy`` hook
    and the potential -F·x of the world's external (dead-load) forces.

    Parameters
    ----------
    world : World
    state : State
        Its positions, p_U, time and stimulus states (the stimulus fields) are used.

    Returns
    -------
    scalar
        In (kT/v0) Delta0^3.
    """
    model = frc.elastic_model(world)
    fields = environment(world, state.positions, state.t, state.stimulus_state)
    total = sum(
        frc.gel_energy(x, gel, p, env, model)
        for x, gel, p, env in zip(state.positions, world.gels, state.p_u, fields, strict=True)
    )
    if world.extra_energy is not None:
        total = total + world.extra_energy(tuple(state.positions))
    if world.external_forces is not None:  # potential of the dead loads, -F . x
        total = total - sum(
            jnp.sum(f * x) for f, x in zip(world.external_forces, state.positions, strict=True)
        )
    return total


def _gel_observables(gel, x, v, p, fields):
    kinematics = kin.element_kinematics(x)
    mask = gel.element_mask
    volume = jnp.where(mask, kinematics.volume, 0.0)
    phi = jnp.where(mask, gel.fields.phi0 / jnp.where(mask, kinematics.volume, 1.0), 0.0)
    lam_bar = jnp.where(mask, kin.mean_stretch(kinematics.i1), 0.0)
    mass = jnp.where(mask, gel.fields.phi0, 0.0)  # phi V = phi0 V0 per element
    centroid = jnp.sum(kin.element_centroids(x) * mass, axis=(1, 2, 3)) / jnp.sum(mass)
    n_active = jnp.sum(mask)
    speed = jnp.sqrt(jnp.sum(v * v, axis=0))
    return {
        "centroid": centroid,
        "mean_stretch": jnp.sum(jnp.where(mask, jnp.cbrt(volume), 0.0)) / n_active,
        "max_speed": jnp.max(jnp.where(gel.node_mask, speed, 0.0)),
        "volume": volume,
        "phi": phi,
        "p_u": jnp.where(mask, p, 0.0),
        "lam_bar": lam_bar,
        **fields,
    }


@jax.jit
def device_observables(world: World, state: State) -> dict:
    """:func:`observe` as device arrays, jitted (and vmappable over stacked worlds and
    states, :mod:`gelbots.batch`); same keys and units."""
    fields = environment(world, state.positions, state.t, state.stimulus_state)
    gels = tuple(
        _gel_observables(gel, x, v, p, env)
        for gel, x, v, p, env in zip(
            world.gels, state.positions, state.velocities, state.p_u, fields, strict=True
        )
    )
    aux = {}
    if world.node_velocity is not None:
        model = frc.elastic_model(world)
        forces, drags = [], []
        for g, gel in enumerate(world.gels):
            f = frc.gel_forces(state.positions[g], gel, state.p_u[g], fields[g], model)
            forces.append(f[0])
            response = f[1]
            data = kin.assemble_uniform(
                jnp.stack(
                    [
                        jnp.where(gel.element_mask, response.volume, 0.0),
                        jnp.where(gel.element_mask, response.phi, 0.0),
                    ]
                )
            )
            drags.append(frc.node_drag(gel, data[0], data[1]))
        if world.extra_energy is not None:
            extra = jax.grad(world.extra_energy)(tuple(state.positions))
            forces = [f - e for f, e in zip(forces, extra, strict=True)]
        if world.external_forces is not None:
            forces = [f + e for f, e in zip(forces, world.external_forces, strict=True)]
        _, aux = world.node_velocity(
            tuple(state.positions),
            tuple(forces),
            tuple(drags),
            tuple(g.node_mask for g in world.gels),
            state.t,
        )
    return {
        "t": state.t,
        "dt": state.dt,
        "energy": total_free_energy(world, state),
        "max_speed": jnp.max(jnp.stack([g["max_speed"] for g in gels])),
        "gels": gels,
        "aux": aux,
    }


def observe(world: World, state: State) -> dict:
    """Observables of a state, as numpy values.

    Returns
    -------
    dict
        ``t``, ``dt`` (tau0); ``energy`` (total free energy, (kT/v0) Delta0^3); ``max_speed``
        (largest node speed, Delta0/tau0); ``gels``: one dict per gel with ``centroid`` (3,)
        (polymer-mass centroid), ``mean_stretch`` (mean of V^1/3 over active elements),
        ``max_speed``, and per-element (Nx, Ny, Nz) ``volume``, ``phi``, ``p_u``, ``lam_bar``
        (inactive elements hold 0) and every stimulus field by name (e.g. ``temperature`` in
        °C, given in inactive elements too); ``aux``: the
        ``node_velocity`` hook's aux dict at this state ({} without a hook).
    """
    return jax.device_get(device_observables(world, state))


@jax.jit
def _max_speed(state: State):
    return jnp.max(jnp.stack([jnp.max(jnp.sum(v * v, axis=0)) for v in state.velocities]))


def max_node_speed(state: State) -> float:
    """Largest node speed of a state (Delta0/tau0)."""
    return float(np.sqrt(_max_speed(state)))


# ---------------------------------------------------------------------------------------------
# Failures


def step_failure(world: World, state: State, context: str) -> StepFailure:
    """The :class:`StepFailure` of a failed state (``state.status == 1``).

    Parameters
    ----------
    world : World
    state : State
        A state whose last step attempt failed (its ``fail_gel``, ``fail_element`` and
        ``fail_reason`` tell where and why).
    context : str
        What failed, the start of the message (e.g. "time step fell below dt_min = 1e-06").

    Returns
    -------
    StepFailure
        Naming the gel, the element (index and centre position, Delta0) and the reason; its
        ``.state`` is ``state`` with the failure status cleared (the last good state).
    """
    code = int(state.fail_reason)
    good = replace(state, status=jnp.zeros_like(state.status))
    if code == TOO_STIFF:  # no element to blame: the estimate is a minimum over all nodes
        message = (
            f"{context} at t = {float(state.t):.6g}: the stability estimate dt_stable = "
            f"{float(state.dt_stable):.3g} tau0: {REASONS[code]}; the last good state is kept "
            "on the exception (.state)"
        )
        return StepFailure(message, good, "", (), (), REASONS[code])
    g = int(state.fail_gel)
    gel = world.gels[g]
    element = tuple(int(i) for i in np.unravel_index(int(state.fail_element), gel.shape))
    corners = np.asarray(state.positions[g])[
        :, element[0] : element[0] + 2, element[1] : element[1] + 2, element[2] : element[2] + 2
    ]
    position = tuple(float(c) for c in corners.reshape(3, -1).mean(axis=1))
    reason = REASONS.get(code, f"code {code}")
    message = (
        f"{context} at t = {float(state.t):.6g}: gel {gel.name!r}, element {element} at "
        f"({position[0]:.4g}, {position[1]:.4g}, {position[2]:.4g}): {reason}; the last good "
        "state is kept on the exception (.state)"
    )
    return StepFailure(message, good, gel.name, element, position, reason)


def stable_time_step(state: State) -> float:
    """Stability estimate of docs/model.md §4.6 at the state's positions, tau0 (no safety factor)."""
    return float(state.dt_stable)


__all__ = [
    "FORCE_PATHS",
    "INTEGRATORS",
    "P_U_MODES",
    "REASONS",
    "Numerics",
    "State",
    "StepFailure",
    "device_observables",
    "evaluate",
    "init_state",
    "environment",
    "initial_stimulus_state",
    "max_node_speed",
    "observe",
    "explicit_chunk",
    "restart_shared_states",
    "stable_time_step",
    "step",
    "step_failure",
    "total_free_energy",
    "traced_numerics",
]
