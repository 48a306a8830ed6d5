"""Backward-Euler time steps of the gLSM node dynamics by Newton-Krylov (docs/model.md §4.5-4.6).

The node dynamics dr/dt = v(r, t) (docs/model.md eq. 4.3 with constraints and hooks, exactly the
velocity of :func:`gelbots.engine.evaluate`) is advanced by one backward-Euler step

    G(r) = r - r_n - dt v(r, t_n + dt) = 0,

solved by Newton's method, matrix-free:

* the Jacobian dG/dr = I - dt dv/dr is applied by ``jax.linearize`` (one linearisation per
  Newton iteration, then one cheap Jacobian-vector product per Krylov iteration);
* the linear system dG/dr delta = -G is solved by restarted, right-preconditioned flexible
  GMRES (:func:`gelbots.krylov.fgmres`: its tolerance bounds the true residual) to the relative
  residual eta_k, the Eisenstat-Walker forcing term (choice 2, SIAM J. Sci. Comput. 17, 16,
  1996): eta_0 = ``forcing_max``, eta_k = 0.9 (|G_k| / |G_k-1|)^2 (kept >= 0.9 eta_k-1^2 when
  that exceeds 0.1), and no smaller than needed to bring max |G| to newton_tol / 2, all within
  [``linear_tol``, ``forcing_max``]. Early iterations, far from the root, are solved loosely;
  the last ones as tightly as the quadratic convergence can use;
* the preconditioner is a geometric multigrid V-cycle (:mod:`gelbots.multigrid`) or block
  Jacobi over nodes: the 3 x 3 diagonal block of every node. Nodes two apart along some
  axis share no element, so v at a node does not depend on the position of another node of
  its parity class (i mod 2, j mod 2, k mod 2); 2^3 classes x 3 components = 24 products with
  the Jacobian give all diagonal blocks at once. It is built once per step, at the initial
  guess;
* a backtracking line search halves the Newton step until |G|_2 decreases (Armijo, 1e-4);
* the solve has converged when max |G| <= ``newton_tol`` (Delta0). A step whose solve did
  not converge is never accepted: it is cut by ``failure_shrink`` and retried; below
  ``dt_min`` the run stops and the run program (:mod:`gelbots.run.loop`) raises
  :class:`~gelbots.engine.StepFailure` with the last good state.

Step size: the local error of the step is estimated as (dt/2) max_a |v_a(t_n+1) - v_a(t_n)|
(the difference between the backward- and forward-Euler updates, both first order, halved).
A step is accepted when it is at most ``error_tol`` (Delta0); the next step is
dt 0.9 (error_tol/error)^(1/2), limited to [``shrink_limit``, ``growth_limit``] times dt and to
``dt_max``. Near equilibrium v -> 0, so dt grows without bound (up to ``dt_max``): the last
steps are Newton iterations on v(r) = 0 and reach the equilibrium in a few large steps.

End state only (``error_tol = inf``): every converged step is accepted and dt grows by
``growth_limit`` per step. A first step much longer than the slowest relaxation time of the gel
(``Numerics.dt``) then goes to the equilibrium at once: backward Euler damps a mode of
relaxation time tau by 1 / (1 + dt / tau), and with dt -> inf its equation becomes v(r) = 0,
solved by Newton's method from the start state (pseudo-transient continuation). The path is
not followed, so this is for states whose end does not depend on it (no friction).

Contact (plates, :mod:`gelbots.contact`): the active set is frozen during a Newton solve. The
``node_velocity`` hook decides which nodes are on a plate from the positions at the start of
the step (r_n, already projected into the gap); within the solve it applies its pressed /
released rule and friction law to the forces at the iterate, so the residual is continuous
(v_z = max(0, F_z/drag) on the bottom plate). After the solve the ``project`` hook clips the
new positions into the gap, and the accepted state is evaluated with the live hook. A contact
change between steps changes v, which the error estimate sees and resolves by a smaller step.

p_U, stimulus states and fields are taken at t_n + dt (steady p_U at r; kinetic p_U by the exact update
at the lam_bar of r), consistent with backward Euler. The guards of docs/model.md §4.6 apply to the
new state as in the explicit step (:mod:`gelbots.engine`).

Choosing the integrator (``Numerics.integrator = "auto"``, :func:`choose_integrator`): the
implicit step is used when the requested step scale (min of ``dt_max`` and the observation
interval, or the time to ``t_end``) exceeds :data:`AUTO_RATIO` = 100 explicit steps
(``safety`` x dt_stable, docs/model.md §4.6, at most ``dt_max``).

Time in tau0, lengths in Delta0.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from functools import partial

import jax
import jax.numpy as jnp

from gelbots import engine, krylov, multigrid
from gelbots import forces as frc
from gelbots.errors import GelbotsInputError, require_choice
from gelbots.lattice import World

#: "auto" picks the implicit step when it spans more than this many explicit steps: about the
#: measured break-even on a 2-core CPU, where an implicit step costs as much as 90-150 explicit
#: ones (free 16^3 and 32^3 cubes, the walking bot; docs/performance.md).
AUTO_RATIO = 100.0
#: Preconditioners of :class:`ImplicitOptions`.
PRECONDITIONERS = ("multigrid", "block-jacobi")
_ARMIJO = 1e-4
_PARITIES = tuple((a, b, c) for a in (0, 1) for b in (0, 1) for c in (0, 1))


@dataclass(frozen=True)
class ImplicitOptions:
    """Settings of the backward-Euler integrator (validated; only ``krylov_dim`` shapes the
    compiled step, the other values are traced).

    Parameters
    ----------
    error_tol : float
        Largest accepted local error estimate per step, Delta0; ``inf`` accepts every converged
        step (end state only, module doc).
    newton_tol : float
        Convergence of the Newton solve: max |G| <= newton_tol, Delta0.
    max_iterations : int
        Newton iterations per attempt before it counts as failed.
    linear_tol : float
        Tightest relative residual asked of the GMRES solve of a Newton step (the forcing
        term never goes below it).
    forcing_max : float
        Loosest relative residual of a GMRES solve, that of the first Newton iteration (the
        Eisenstat-Walker forcing term stays at or below it; with forcing_max <= linear_tol
        every solve uses linear_tol).
    krylov_dim : int
        GMRES restart length (memory: 2 krylov_dim + 1 vectors of the node state).
    max_restarts : int
        GMRES restart cycles per Newton step.
    max_backtracks : int
        Halvings of the Newton step in the line search before the attempt fails.
    growth_limit, shrink_limit : float
        Bounds of the factor by which the error controller changes dt (> 1 and in (0, 1)).
    failure_shrink : float
        Factor applied to dt after a failed solve or a guard violation, in (0, 1).
    preconditioner : {"multigrid", "block-jacobi"}
        Of the GMRES solves: a geometric multigrid V-cycle per gel (:mod:`gelbots.multigrid`,
        iteration counts independent of the gel size) or the 3 x 3 node blocks of the
        Jacobian (cheap to build, iterations grow with the gel size).
    """

    error_tol: float = 1e-3
    newton_tol: float = 1e-6
    max_iterations: int = 10
    linear_tol: float = 1e-3
    forcing_max: float = 0.1
    krylov_dim: int = 40
    max_restarts: int = 5
    max_backtracks: int = 10
    growth_limit: float = 5.0
    shrink_limit: float = 0.2
    failure_shrink: float = 0.25
    preconditioner: str = "multigrid"

    def __post_init__(self) -> None:
        checks = (
            (
                "error_tol",
                self.error_tol,
                self.error_tol > 0.0,
                "must be > 0 (inf: no error control)",
            ),
            ("newton_tol", self.newton_tol, 0.0 <= self.newton_tol < math.inf, "must be >= 0"),
            ("max_iterations", self.max_iterations, self.max_iterations >= 1, "must be >= 1"),
            ("linear_tol", self.linear_tol, 0.0 < self.linear_tol < 1.0, "must be in (0, 1)"),
            ("forcing_max", self.forcing_max, 0.0 < self.forcing_max < 1.0, "must be in (0, 1)"),
            ("krylov_dim", self.krylov_dim, self.krylov_dim >= 1, "must be >= 1"),
            ("max_restarts", self.max_restarts, self.max_restarts >= 1, "must be >= 1"),
            ("max_backtracks", self.max_backtracks, self.max_backtracks >= 0, "must be >= 0"),
            ("growth_limit", self.growth_limit, 1.0 < self.growth_limit < math.inf, "must be > 1"),
            ("shrink_limit", self.shrink_limit, 0.0 < self.shrink_limit < 1.0, "in (0, 1)"),
            ("failure_shrink", self.failure_shrink, 0.0 < self.failure_shrink < 1.0, "in (0, 1)"),
        )
        for name, value, ok, rule in checks:
            if not ok:
                raise GelbotsInputError(f"numerics.implicit.{name} = {value!r} {rule}")
        require_choice("numerics.implicit.preconditioner", self.preconditioner, PRECONDITIONERS)


def options_of(numerics: engine.Numerics) -> ImplicitOptions:
    """The :class:`ImplicitOptions` of a :class:`~gelbots.engine.Numerics` (defaults if None)."""
    options = numerics.implicit
    if options is None:
        return ImplicitOptions()
    if not isinstance(options, ImplicitOptions):
        raise GelbotsInputError(
            f"numerics.implicit must be an ImplicitOptions or None, got {type(options).__name__}"
        )
    return options


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class _Solver:
    """ImplicitOptions as the compiled step sees them: values traced (changing them does not
    recompile), the Krylov dimension (array shapes) static."""

    error_tol: jax.Array
    newton_tol: jax.Array
    max_iterations: jax.Array
    linear_tol: jax.Array
    forcing_max: jax.Array
    max_restarts: jax.Array
    max_backtracks: jax.Array
    growth_limit: jax.Array
    shrink_limit: jax.Array
    failure_shrink: jax.Array
    krylov_dim: int = dataclasses.field(default=40, metadata={"static": True})
    preconditioner: str = dataclasses.field(default="multigrid", metadata={"static": True})


def traced_options(options: ImplicitOptions) -> _Solver:
    """The traced form of :class:`ImplicitOptions` taken by :func:`step`."""
    if isinstance(options, _Solver):
        return options
    static = ("krylov_dim", "preconditioner")
    values = {
        f.name: jnp.asarray(getattr(options, f.name))
        for f in dataclasses.fields(_Solver)
        if f.name not in static
    }
    return _Solver(**values, **{name: getattr(options, name) for name in static})


def choose_integrator(numerics: engine.Numerics, dt_stable: float, scale: float) -> str:
    """The integrator of the "auto" rule: "implicit" if one step of the requested scale spans
    more than :data:`AUTO_RATIO` explicit steps, else "explicit".

    Parameters
    ----------
    numerics : Numerics
    dt_stable : float
        Explicit stability estimate of docs/model.md §4.6 at the current state, tau0.
    scale : float
        Requested output / step interval, tau0 (observation interval or time to the end).

    Returns
    -------
    {"explicit", "implicit"}
    """
    explicit_dt = numerics.dt_max
    if numerics.safety is not None:
        explicit_dt = min(explicit_dt, numerics.safety * dt_stable)
    implicit_dt = min(numerics.dt_max, scale)
    return "implicit" if implicit_dt > AUTO_RATIO * explicit_dt else "explicit"


# ---------------------------------------------------------------------------------------------
# Small pytree helpers (node states are tuples over gels of (3, X, Y, Z) arrays)


def _axpy(alpha, x, y):
    return jax.tree_util.tree_map(lambda u, v: alpha * u + v, x, y)


def _max_abs(tree):
    return jnp.max(jnp.stack([jnp.max(jnp.abs(leaf)) for leaf in jax.tree_util.tree_leaves(tree)]))


def _norm(tree):
    """Euclidean norm; NaN counts as infinite (a bad trial never passes the line search)."""
    total = sum(jnp.sum(leaf * leaf) for leaf in jax.tree_util.tree_leaves(tree))
    return jnp.where(jnp.isfinite(total), jnp.sqrt(total), jnp.inf)


# ---------------------------------------------------------------------------------------------
# Residual, preconditioner, Newton solve


def _frozen_contact(world: World, contact_positions) -> World:
    """The world with its velocity hook deciding contact from ``contact_positions``."""
    if world.node_velocity is None:
        return world
    hook = world.node_velocity

    def frozen(positions, forces, drag, active, t):
        del positions
        return hook(contact_positions, forces, drag, active, t)

    return dataclasses.replace(world, node_velocity=frozen)


def _residual_function(world: World, config, state: engine.State, dt, t_new):
    """G(r) = r - r_n - dt v(r, t_new) with the contact set of r_n (tuples over gels)."""
    frozen = _frozen_contact(world, state.positions)

    def residual(positions):
        velocities = engine.evaluate(frozen, config, positions, state, dt, t_new).velocities
        return jax.tree_util.tree_map(
            lambda x, x0, v: x - x0 - dt * v, positions, state.positions, velocities
        )

    return residual


def _parity_masks(shape):
    """Float masks (8, X, Y, Z) of the node parity classes (i mod 2, j mod 2, k mod 2)."""
    index = jnp.indices(shape)
    return jnp.stack(
        [
            ((index[0] % 2 == a) & (index[1] % 2 == b) & (index[2] % 2 == c)).astype(jnp.float64)
            for a, b, c in _PARITIES
        ]
    )


def _diagonal_block_inverses(jacobian, positions):
    """Inverse 3 x 3 diagonal blocks of the Jacobian per node, tuple of (X, Y, Z, 3, 3).

    Probe (class p, component d): unit displacement of component d at every node of parity
    class p; the response at a node of class p is column d of its diagonal block.
    """
    masks = tuple(_parity_masks(x.shape[1:]) for x in positions)
    probes = tuple(
        jnp.stack(
            [
                jnp.zeros((3, *m.shape[1:])).at[d].set(m[p])
                for p in range(len(_PARITIES))
                for d in range(3)
            ]
        )
        for m in masks
    )
    responses = jax.lax.map(jacobian, probes, batch_size=3)  # tuple of (24, 3, X, Y, Z)
    inverses = []
    for m, r in zip(masks, responses, strict=True):
        r = r.reshape(len(_PARITIES), 3, *r.shape[1:])  # (class, column d, row i, X, Y, Z)
        block = jnp.einsum("pdi...,p...->...id", r, m)
        inverses.append(jnp.linalg.inv(block))
    return tuple(inverses)


def _apply_block_inverses(inverses, vector):
    return tuple(
        jnp.einsum("...ij,j...->i...", inv, v) for inv, v in zip(inverses, vector, strict=True)
    )


def _line_search(residual, positions, delta, norm0, options: _Solver):
    """Largest alpha in 1, 1/2, ... with |G(r + alpha delta)| <= (1 - 1e-4 alpha) |G(r)|.

    Returns (positions, residual, norm, found)."""

    def trial(alpha):
        x = _axpy(alpha, delta, positions)
        g = residual(x)
        return x, g, _norm(g)

    def rejected(carry):
        alpha, _, _, norm, k = carry
        return (norm > (1.0 - _ARMIJO * alpha) * norm0) & (k <= options.max_backtracks)

    def halve(carry):
        alpha, _, _, _, k = carry
        x, g, norm = trial(0.5 * alpha)
        return 0.5 * alpha, x, g, norm, k + 1

    x, g, norm = trial(jnp.float64(1.0))
    alpha, x, g, norm, _ = jax.lax.while_loop(rejected, halve, (jnp.float64(1.0), x, g, norm, 0))
    return x, g, norm, norm <= (1.0 - _ARMIJO * alpha) * norm0


def _multigrid_preconditioner(world: World, config, state: engine.State, guess, dt, t_new):
    """Per-gel multigrid V-cycles at ``guess`` (p_U and stimulus states of the step start,
    stimulus fields at t_new)."""
    model = frc.elastic_model(world)
    fields = engine.environment(world, guess, t_new, state.stimulus_state)
    hierarchies = tuple(
        multigrid.gel_hierarchy(
            guess[g],
            gel,
            state.p_u[g],
            fields[g],
            model,
            world.fixed[g],
            dt,
            config.mobility,
        )
        for g, gel in enumerate(world.gels)
    )

    def apply(r):
        return tuple(multigrid.precondition(h, x) for h, x in zip(hierarchies, r, strict=True))

    return apply


def _block_jacobi_preconditioner(residual, guess):
    _, jacobian = jax.linearize(residual, guess)
    return partial(_apply_block_inverses, _diagonal_block_inverses(jacobian, guess))


def _forcing(eta_previous, ratio, norm, options: _Solver):
    """The Eisenstat-Walker forcing term of the next linear solve (module doc).

    eta_previous : forcing term of the last solve; ratio : |G_k| / |G_k-1| (2-norms);
    norm : |G_k|_2."""
    eta = 0.9 * ratio**2
    safeguard = 0.9 * eta_previous**2
    eta = jnp.where(safeguard > 0.1, jnp.maximum(eta, safeguard), eta)
    eta = jnp.maximum(eta, 0.5 * options.newton_tol / jnp.maximum(norm, 1e-300))
    return jnp.maximum(jnp.minimum(eta, options.forcing_max), options.linear_tol)


def _newton(residual, guess, g, preconditioner, options: _Solver):
    """Solve G(r) = 0 from ``guess``, where G is ``g``; returns (r, G(r), converged).

    ``preconditioner`` (built once per step, at the guess) is reused by every Newton iteration
    of the solve; each linear solve stops at the forcing term of :func:`_forcing`.
    """

    def running(carry):
        _, g, _, iteration, failed, _ = carry
        return (_max_abs(g) > options.newton_tol) & ~failed & (iteration < options.max_iterations)

    def iterate(carry):
        x, g, norm, iteration, _, eta = carry
        _, jacobian = jax.linearize(residual, x)
        minus_g = jax.tree_util.tree_map(jnp.negative, g)
        solve = krylov.fgmres(
            jacobian,
            minus_g,
            preconditioner,
            tol=eta,
            restart=options.krylov_dim,
            max_restarts=options.max_restarts,
            storage=multigrid.PRECISION if options.preconditioner == "multigrid" else None,
        )
        x, g, new_norm, found = _line_search(residual, x, solve.x, norm, options)
        eta = _forcing(eta, new_norm / norm, new_norm, options)
        return x, g, new_norm, iteration + 1, ~found, eta

    norm = _norm(g)
    eta = jnp.maximum(options.forcing_max, options.linear_tol)
    carry = (guess, g, norm, jnp.int32(0), ~jnp.isfinite(norm), eta)
    x, g, _, _, failed, _ = jax.lax.while_loop(running, iterate, carry)
    return x, g, ~failed & (_max_abs(g) <= options.newton_tol)


def _hold_stopped_components(start, positions, g):
    """Components whose velocity at the solution is zero keep their start value, the exact
    backward-Euler solution there (a node pressed on a plate: v_z = max(0, F_z/drag) = 0 under
    the frozen contact set; clamped and wall components). They are found from the final
    residual without another evaluation: G = r - r_n - dt v equals r - r_n exactly where v is
    zero. The Newton solve leaves such a component off by up to ``newton_tol``, and over many
    steps that error walked pressed nodes out of the plate's contact band, released them and
    made the error controller reject step after step."""
    return tuple(
        jnp.where(residual == x - x0, x0, x)
        for x0, x, residual in zip(start, positions, g, strict=True)
    )


def _worst_node(world: World, g):
    """(gel, flat element index) at the node with the largest |G| (failure report)."""
    worst = jnp.stack([jnp.max(jnp.abs(x)) for x in g])
    gel = jnp.argmax(worst).astype(jnp.int32)
    elements = []
    for x, model in zip(g, world.gels, strict=True):
        node = jnp.unravel_index(jnp.argmax(jnp.max(jnp.abs(x), axis=0)), x.shape[1:])
        index = [jnp.minimum(i, n - 1) for i, n in zip(node, model.shape, strict=True)]
        elements.append(jnp.ravel_multi_index(tuple(index), model.shape, mode="clip"))
    return gel, jnp.stack(elements)[gel].astype(jnp.int32)


# ---------------------------------------------------------------------------------------------
# Step and chunk


def step(
    world: World, numerics, options: ImplicitOptions, state: engine.State, t_end
) -> engine.State:
    """One backward-Euler step attempt (pure, jit-friendly): accept or reject it.

    Parameters
    ----------
    world : World
    numerics : Numerics or its traced form (:func:`gelbots.engine.traced_numerics`)
        dt_max, dt_min and the p_U mode are used (``safety`` is not: the step is stable).
    options : ImplicitOptions or its traced form (:func:`traced_options`)
    state : State
    t_end : scalar
        Do not step past this time (tau0); at or after it, and after a failure, the state is
        returned unchanged.

    Returns
    -------
    State
        ``dt`` is the next step proposed by the error controller; ``streak`` stays 0.
    """
    config = engine.traced_numerics(numerics)
    options = traced_options(options)
    remaining = t_end - state.t
    active = (state.status == 0) & (remaining > 0.0)
    dt_cap = jnp.minimum(state.dt, config.dt_max)
    landing = dt_cap >= remaining
    dt = jnp.where(landing, remaining, dt_cap)
    t_new = jnp.where(landing, t_end, state.t + dt)
    state = dataclasses.replace(
        state,
        stimulus_state=engine.advance_shared_states(
            world, state.stimulus_state, state.positions, state.t, dt, active
        ),
    )

    residual = _residual_function(world, config, state, dt, t_new)
    predictor = _axpy(dt, state.velocities, state.positions)
    if world.project is not None:
        predictor = tuple(world.project(predictor))
    g_predictor, g_start = residual(predictor), residual(state.positions)
    better = _norm(g_predictor) < _norm(g_start)
    guess, g_guess = jax.tree_util.tree_map(
        partial(jnp.where, better), (predictor, g_predictor), (state.positions, g_start)
    )
    if options.preconditioner == "multigrid":
        preconditioner = _multigrid_preconditioner(world, config, state, guess, dt, t_new)
    else:
        preconditioner = _block_jacobi_preconditioner(residual, guess)
    positions, g, converged = _newton(residual, guess, g_guess, preconditioner, options)
    positions = _hold_stopped_components(state.positions, positions, g)
    if world.project is not None:
        positions = tuple(world.project(positions))
    evaluation = engine.evaluate(world, config, positions, state, dt, t_new)

    change = jax.tree_util.tree_map(jnp.subtract, evaluation.velocities, state.velocities)
    error = 0.5 * dt * _max_abs(change)
    valid = converged & (evaluation.code == engine.OK)
    accept = active & valid & (error <= options.error_tol)
    factor = jnp.clip(
        0.9 * jnp.sqrt(options.error_tol / jnp.maximum(error, 1e-300)),
        options.shrink_limit,
        options.growth_limit,
    )
    proposed = dt * factor
    proposed = jnp.where(landing & (factor >= 1.0), jnp.maximum(proposed, state.dt), proposed)
    dt_next = jnp.where(valid, jnp.minimum(proposed, config.dt_max), options.failure_shrink * dt)
    reject = active & ~accept
    fail_gel, fail_element = jax.lax.cond(
        reject & ~converged,
        lambda: _worst_node(world, g),
        lambda: (evaluation.fail_gel, evaluation.fail_element),
    )
    reason = jnp.where(converged, evaluation.code, engine.NO_CONVERGENCE).astype(jnp.int32)

    def pick(new, old):
        return jax.tree_util.tree_map(partial(jnp.where, accept), new, old)

    def rejected_or(value, old):
        return jnp.where(reject, value, old)

    return engine.State(
        t=pick(t_new, state.t),
        dt=jnp.where(active, dt_next, state.dt),
        positions=pick(positions, state.positions),
        velocities=pick(evaluation.velocities, state.velocities),
        p_u=pick(evaluation.p_u, state.p_u),
        stimulus_state=pick(evaluation.stimulus_state, state.stimulus_state),
        dt_stable=pick(evaluation.dt_stable, state.dt_stable),
        steps=state.steps + accept,
        rejections=state.rejections + reject,
        streak=jnp.zeros_like(state.streak),
        status=rejected_or(jnp.where(dt_next < config.dt_min, 1, 0), state.status).astype(
            jnp.int32
        ),
        fail_gel=rejected_or(fail_gel, state.fail_gel).astype(jnp.int32),
        fail_element=rejected_or(fail_element, state.fail_element).astype(jnp.int32),
        fail_reason=rejected_or(reason, state.fail_reason).astype(jnp.int32),
    )


@jax.jit
def _run_chunk(world: World, config, options: _Solver, state, t_end, max_steps):
    def running(carry):
        i, s = carry
        return (i < max_steps) & (s.status == 0) & (s.t < t_end)

    def body(carry):
        i, s = carry
        return i + 1, step(world, config, options, s, t_end)

    return jax.lax.while_loop(running, body, (0, state))[1]


def run_chunk(
    world: World, state: engine.State, t_end: float, numerics: engine.Numerics
) -> engine.State:
    """Up to ``numerics.chunk_steps`` backward-Euler attempts toward ``t_end``, compiled.

    Called by :func:`gelbots.integrators.run_chunk` (and so by every run program of
    :mod:`gelbots.run.loop`) when ``numerics.integrator`` is "implicit".

    Parameters
    ----------
    world : World
    state : State
    t_end : float
        Target time, tau0.
    numerics : Numerics
        ``numerics.implicit`` holds the :class:`ImplicitOptions` (None: defaults).

    Returns
    -------
    State
        ``status == 1`` when dt fell below ``dt_min`` (the caller raises StepFailure).
    """
    t_end = jnp.asarray(float(t_end), dtype=jnp.float64)
    config = engine.traced_numerics(numerics)
    options = traced_options(options_of(numerics))
    return _run_chunk(world, config, options, state, t_end, numerics.chunk_steps)


__all__ = [
    "AUTO_RATIO",
    "ImplicitOptions",
    "choose_integrator",
    "options_of",
    "run_chunk",
    "step",
    "traced_options",
]
