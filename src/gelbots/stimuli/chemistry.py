"""The chemistry stimulus: a reagent, the heat of its reaction on the gels' catalyst and an
optional signal species, on the solution box around the gels (:mod:`gelbots.solution`,
:mod:`gelbots.physics.chemistry`, docs/chemistry.md).

Its state belongs to the whole world (:attr:`Stimulus.shared`): the tuple

    (c, theta, s, sigma, totals, read_0, read_1, ...)

of the reagent content per unit volume c (nx, ny, nz), the temperature rise theta (K), the
solvent fraction s = 1 - phi of every cell at the last step (the reagent in the solvent is
u = c / s), the signal content sigma, the running totals (10,) of what crossed the box faces,
was fed, reacted, heated and was released (for the balances), the box's clock and its present
interval (:data:`TOTALS`), and per gel g what its
elements read from the cells at the last step (``read_g``, :meth:`Chemistry.element_reads`). It is stored in
:attr:`gelbots.engine.State.stimulus_state` ``["chemistry"]``, so it is checkpointed and
resumed like the mechanics, and it batches.

The box is advanced at the start of a step attempt its present interval or more past the
box's last step (the box step being that whole time; its clock starts at the run's start),
with the gels of the accepted state there (:func:`gelbots.engine.advance_shared_states`), so
the solves cost a fraction of the steps of the gels [CHOICE: the reagent and heat fields
change over the gel's times, >> ``interval`` = 1 tau0 by default; the attempt reads the box
as stepped]. The interval starts at ``interval``; with ``max_interval`` longer, after each
box step it is scaled to bring a change of ``change_tol`` in what the elements read, at most
doubled, up to ``max_interval`` (:meth:`Chemistry.next_interval`): a box whose fields barely
move is then stepped less often. Every phase change of a run (a protocol step) steps the
box at once and restarts its interval (:meth:`Chemistry.restart_world_state`). Under ``jax.vmap`` (batched runs) the branch is a select, and the box is solved
at every mechanical step. One box step of dt (operator splitting, all backward Euler,
:func:`gelbots.solution.implicit_step`):

1. the gels' polymer, catalyst, signal release and reagent feed are spread onto the cells from
   the element centres (trilinear weights): phi and s of every cell, c_cat = a phi/phi0
   (chemistry eq. 2; an element holds the catalyst a V0 of its undeformed cube, V0 = 1
   Delta0^3), and the reagent fed to the elements of each region (a supply aimed at a block
   follows it as it moves);
2. the reagent (chemistry eq. 1, the feed its source) with the reaction rate at the old theta
   (linear in c);
3. the heat (chemistry eq. 4) with the reaction's heat release at the new c: the heat
   released is exactly (-dH) times what reacted;
4. the signal (chemistry eq. 6), when there is one;
5. every element reads u = c/s, theta and sigma/s from the cells with the same weights
   (one window of 2 x 2 x 2 cells per element, :func:`gelbots.solution.gather`), kept in the
   state until the next box step: environment fields ``"reagent"``,
   ``"heating"`` (read by chi0 through :func:`gelbots.physics.chemistry.local_temperature`)
   and, with a signal, ``"signal"`` and ``"signal_chi"``.

Why backward Euler for heat rather than a quasi-static solve: with alpha ~ 1000 Delta0^2/tau0
the heat's diffusion time over a box of 50 Delta0 is ~2.5 tau0, short against the gel's
(~1e2 tau0) but not always against a protocol step; backward Euler is unconditionally stable,
keeps the heat stored in the solution in the energy balance, and becomes the quasi-static
solve when dt is long against that time. The reagent (D ~ 7) uses the same scheme for the
same stability reason: a box step of ``interval`` = 1 tau0 is 7 h^2/D for cells of 1 Delta0.

Units: Delta0, tau0, K (theta), °C (reference temperature), bath concentration.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import ClassVar

import jax
import jax.numpy as jnp

from gelbots import solution
from gelbots.errors import GelbotsInputError
from gelbots.physics import chemistry as chem
from gelbots.stimuli.base import ElementSite, Stimulus

#: Name of the chemistry stimulus (its key in the world's stimuli and the state).
CHEMISTRY = "chemistry"
#: The element fields a chemistry stimulus adds to the environment and the series.
CHEMISTRY_FIELDS = (chem.REAGENT, chem.HEATING, chem.SIGNAL)
#: The running totals of the state, in order (content x Delta0^3; heat in K Delta0^3).
TOTALS = (
    "reagent_in",
    "reagent_reacted",
    "reagent_fed",
    "heat_in",
    "heat_released",
    "signal_in",
    "signal_released",
    "signal_decayed",
    "time",
    "interval",
)
#: Index of the box's clock (time of its last step, tau0) in the totals.
CLOCK = TOTALS.index("time")
#: Index of the box's present interval (tau0; 0: step at the next evaluation) in the totals.
INTERVAL = TOTALS.index("interval")
#: Relative shortfall of the time since the box's last step that still counts as a whole
#: ``interval`` (five steps of 0.2 tau0 add up to 0.9999999999999999: without it the box
#: would wait for a sixth).
CLOCK_ROUNDING = 1e-9
#: Largest polymer fraction of a cell (keeps the solvent fraction of a cell positive where
#: the centres of a collapsed gel crowd).
MAX_CELL_PHI = 0.9


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Chemistry(Stimulus):
    """The solution box and its reagent, heat and signal (build with :func:`chemistry_stimulus`).

    Attributes
    ----------
    reagent, heat, signal : gelbots.solution.BoxSolver
        The box, the faces of each field (per box face: the outside value, bath
        concentration, theta = temperature above the bath in K, signal; and the transfer
        resistance) and its free diffusivity D, alpha, D_s, Delta0^2/tau0 (chemistry eqs. 1,
        4, 6), with the eigenbases of the box's exact inverse, built once
        (:func:`gelbots.solution.box_solver`).
    rate : array ()
        k_ref, 1/tau0 per unit catalyst at ``reference_temperature`` (chemistry eq. 3).
    activation_energy : array ()
        E_a, J/mol.
    reference_temperature : array ()
        T_ref, °C: the bath temperature at which ``rate`` holds (theta = 0).
    heat_rise : array ()
        Q = (-dH)/(rho c_p), K per unit of reagent reacted.
    signal_decay : array ()
        mu, 1/tau0.
    chi_signal : array ()
        chi_s (chemistry eq. 6).
    initial_reagent : array ()
        u everywhere at the start.
    interval : array ()
        Shortest mechanical time between two steps of the box, and the first, tau0.
    max_interval : array ()
        Longest, tau0 (= ``interval``: a fixed interval).
    change_tol : array ()
        Largest change of what an element reads (u and sigma/s in bath units, theta in K)
        that one box step should bring: the next interval is the last one scaled to it, at
        most doubled, within [``interval``, ``max_interval``] (:meth:`next_interval`).
    phi0, loading, release : tuple of arrays (Nx, Ny, Nz)
        Per gel: as-prepared polymer fraction, catalyst loading a, signal release rate per
        unit of polymer (q e), 1/tau0; 0 outside the gel's elements.
    feed : array (n_regions,)
        Reagent delivered to every element of each world region, per Delta0^3 of undeformed
        element and tau0 (a supply aimed at a block that follows it as it moves, switched by
        protocol steps: :meth:`with_feed`; chemistry eq. 1's source).
    region_names : tuple of str
        The world's regions, the order of ``feed`` (static).
    with_signal : bool
        Solve the signal species (static).
    adaptive : bool
        ``max_interval`` > ``interval``: the interval follows the reads' change (static, set
        by :func:`chemistry_stimulus`; off, a box step skips measuring that change, which
        costs ~1 ms a box step in the 32^3 benchmark).
    tol : float
        Relative residual of the conjugate-gradient solves (static; default 1e-4 [CHOICE]:
        the contents are updated from the fluxes, so the balances are exact whatever the
        residual, which only makes a box step slightly less implicit; the examples' numbers
        move by 1e-7 to 1e-3 relative from 1e-5, docs/chemistry.md).
    maxiter : int
        Most conjugate-gradient iterations per solve (static).
    """

    shared: ClassVar[bool] = True
    #: the box steps every ``interval``; batched, it would be solved at every mechanical step
    #: (10-40x the solves of the runs alone for a bot's steps of ~0.1 tau0)
    lockstep_batches: ClassVar[bool] = False

    reagent: solution.BoxSolver
    heat: solution.BoxSolver
    signal: solution.BoxSolver
    rate: jax.Array
    activation_energy: jax.Array
    reference_temperature: jax.Array
    heat_rise: jax.Array
    signal_decay: jax.Array
    chi_signal: jax.Array
    initial_reagent: jax.Array
    interval: jax.Array
    max_interval: jax.Array
    change_tol: jax.Array
    phi0: tuple
    loading: tuple
    release: tuple
    feed: jax.Array
    region_names: tuple[str, ...] = field(default=(), metadata={"static": True})
    with_signal: bool = field(default=False, metadata={"static": True})
    adaptive: bool = field(default=False, metadata={"static": True})
    tol: float = field(default=1e-4, metadata={"static": True})
    maxiter: int = field(default=200, metadata={"static": True})

    @property
    def box(self) -> solution.SolutionBox:
        """The solution box (that of every field's solver)."""
        return self.reagent.box

    # -- coupling to the gels -----------------------------------------------------------------

    def site_weights(self, sites: tuple[ElementSite, ...]) -> tuple:
        """Per gel, the cells around every element centre and their trilinear weights
        (:func:`gelbots.solution.cell_weights`), shared by the spread and the reads of a step."""
        return tuple(solution.cell_weights(self.box, site.centroids) for site in sites)

    def cell_amounts(self, sites: tuple[ElementSite, ...], weights: tuple):
        """Polymer fraction phi, catalyst c_cat, reagent feed and signal release rate per cell
        (each (nx, ny, nz); the release 0 without a signal), spread from the elements of every
        gel with their :meth:`site_weights` (step 1)."""
        amounts = 0.0
        for site, site_weights, phi0, loading, emits in zip(
            sites, weights, self.phi0, self.loading, self.release, strict=True
        ):
            # an element holds the catalyst a V0 of its undeformed cube: c_cat = a phi/phi0
            per_element = [phi0, loading] + ([emits * phi0] if self.with_signal else [])
            amounts = amounts + solution.spread(
                self.box, site_weights, jnp.where(site.element_mask, jnp.stack(per_element), 0.0)
            )
        polymer, catalyst = amounts[:2]
        release = amounts[2] if self.with_signal else 0.0
        return (
            jnp.minimum(polymer, MAX_CELL_PHI),
            catalyst,
            self._cell_feed(sites, weights),
            release,
        )

    def _cell_feed(self, sites: tuple[ElementSite, ...], weights: tuple):
        """The reagent fed per cell (nx, ny, nz), spread from the elements of the fed regions;
        nothing spread while no region is fed (a scatter saved at every box step of a run
        without a feed)."""

        def spread_feed():
            fed = 0.0
            for site, site_weights in zip(sites, weights, strict=True):
                per_element = jnp.where(site.element_mask, self.feed[site.region_index], 0.0)
                fed = fed + solution.spread(self.box, site_weights, per_element[None])[0]
            return fed

        return jax.lax.cond(
            jnp.any(self.feed != 0.0), spread_feed, lambda: jnp.zeros(self.box.shape)
        )

    def element_reads(self, state: tuple, weights: tuple) -> tuple:
        """Per gel, u = c/s, theta and (with a signal) sigma/s read at the element centres
        from the cells with the :meth:`site_weights` of the spreading, array (2 or 3, Nx, Ny,
        Nz)."""
        content, theta, solvent, sigma = state[:4]
        cells = [content / solvent, theta] + ([sigma / solvent] if self.with_signal else [])
        cells = jnp.stack(cells)
        return tuple(solution.gather(site_weights, cells) for site_weights in weights)

    def fields(self, t, site: ElementSite, state) -> dict[str, jax.Array]:
        del t
        read = state[5 + site.gel_index]  # the box and the elements at its last step
        values = {chem.REAGENT: read[0], chem.HEATING: read[1]}
        if self.with_signal:
            values[chem.SIGNAL] = read[2]
            values[chem.SIGNAL_CHI] = chem.signal_chi(self.chi_signal, read[2])
        return values

    def with_reagent_faces(self, values) -> Chemistry:
        """The stimulus with the reagent held at new values on some box faces (a protocol
        step's switched supply; the others and every resistance unchanged, the same shapes: no
        recompilation).

        Parameters
        ----------
        values : mapping of str to float
            Reagent (bath units) per face name of :data:`gelbots.solution.FACES`.
        """
        held = self.reagent.faces.value
        for face, value in values.items():
            held = held.at[solution.FACES.index(face)].set(float(value))
        return replace(self, reagent=self.reagent.with_face_values(held))

    def with_feed(self, rates) -> Chemistry:
        """The stimulus with the reagent fed to some regions at new rates (a protocol step's
        switched feed; the other regions unchanged, the same shapes: no recompilation).

        Parameters
        ----------
        rates : mapping of str to float
            Reagent per Delta0^3 of undeformed element and tau0 per world region name.

        Raises
        ------
        GelbotsInputError
            On a region the world does not have.
        """
        feed = self.feed
        for region, rate in rates.items():
            if region not in self.region_names:
                raise GelbotsInputError(
                    f"feed: unknown region {region!r}; regions are " + ", ".join(self.region_names)
                )
            feed = feed.at[self.region_names.index(region)].set(float(rate))
        return replace(self, feed=feed)

    # -- the world state ----------------------------------------------------------------------

    def initial_world_state(self, sites: tuple[ElementSite, ...], t) -> tuple:
        """u = ``initial_reagent`` everywhere, theta = 0, no signal, totals 0, the box's
        clock at ``t`` and its interval the shortest."""
        weights = self.site_weights(sites)
        phi = self.cell_amounts(sites, weights)[0]
        shape = self.box.shape
        state = (
            (1.0 - phi) * self.initial_reagent,
            jnp.zeros(shape),
            1.0 - phi,
            jnp.zeros(shape),
            jnp.zeros(len(TOTALS)).at[CLOCK].set(t).at[INTERVAL].set(self.interval),
        )
        return (*state, *self.element_reads(state, weights))

    def world_step_due(self, state: tuple, t, dt) -> jax.Array:
        """A box step once its present interval has passed since its last step (whatever
        ``dt``: the evaluation of a start state at a phase change steps a box that is due, and
        a restarted one, :meth:`restart_world_state`; up to :data:`CLOCK_ROUNDING` of it short
        counts as passed), never twice at one time."""
        del dt
        elapsed = t - state[4][CLOCK]
        return (elapsed >= state[4][INTERVAL] * (1.0 - CLOCK_ROUNDING)) & (elapsed > 0.0)

    def restart_world_state(self, state: tuple) -> tuple:
        """The box due at once (stepped at the phase's start, when time has passed since its
        last step), its interval then the shortest again: a protocol step switches the supply
        or the temperatures, and the fields change fastest just after."""
        return (*state[:4], state[4].at[INTERVAL].set(0.0), *state[5:])

    def next_interval(self, interval, step, change) -> jax.Array:
        """The interval after a box step of ``step`` (tau0) whose reads changed by at most
        ``change``: ``step`` scaled to bring ``change_tol``, at most twice the last
        ``interval``, within [``interval``, ``max_interval``] (the change grows with the
        step for fields that move slowly against it)."""
        aimed = step * self.change_tol / jnp.maximum(change, 1e-300)
        return jnp.maximum(
            self.interval, jnp.minimum(jnp.minimum(aimed, 2.0 * interval), self.max_interval)
        )

    def advance_world(self, state: tuple, t, dt, sites: tuple[ElementSite, ...]) -> tuple:
        """Steps 1-4 from the box's last step to ``t`` once that is its present interval or
        more (:meth:`world_step_due`), with the gels at ``sites``."""
        due = self.world_step_due(state, t, dt)
        elapsed = t - state[4][CLOCK]
        return jax.lax.cond(
            due,
            lambda: self._box_step(state, jnp.where(due, elapsed, 1.0), sites),
            lambda: state,
        )

    def _box_step(self, state: tuple, step, sites: tuple[ElementSite, ...]) -> tuple:
        """Steps 1-4 over ``step`` (backward Euler), with the gels at ``sites``."""
        content, theta, solvent_old, sigma, totals = state[:5]
        weights = self.site_weights(sites)
        phi, catalyst, feed, release = self.cell_amounts(sites, weights)
        solvent = 1.0 - phi
        factor = chem.arrhenius_factor(theta, self.reference_temperature, self.activation_energy)
        # r = k(T) c_cat c with c = s u: linear in u, implicit (chemistry eqs. 1-3)
        sink = chem.reaction_rate(self.rate, factor, catalyst, solvent)
        u_new, content_new, reagent = solution.implicit_step(
            self.reagent,
            content,
            step,
            conductivity=chem.gel_diffusivity(self.reagent.conductivity, phi),
            capacity=solvent,
            sink=sink,
            source=feed,
            guess=content / solvent_old,
            tol=self.tol,
            maxiter=self.maxiter,
        )
        heating = chem.heat_release(self.heat_rise, sink * u_new)  # chemistry eq. 4
        # uniform alpha and heat capacity: one exact solve
        _, theta_new, heat = solution.implicit_step(
            self.heat,
            theta,
            step,
            source=heating,
        )
        sigma_new, signal = sigma, solution.StepBalance(0.0, 0.0, 0.0)
        if self.with_signal:
            _, sigma_new, signal = solution.implicit_step(
                self.signal,
                sigma,
                step,
                conductivity=chem.gel_diffusivity(self.signal.conductivity, phi),
                capacity=solvent,
                sink=self.signal_decay * solvent,
                source=release,
                guess=sigma / solvent_old,
                tol=self.tol,
                maxiter=self.maxiter,
            )
        moved = jnp.stack(
            [
                reagent.inflow,
                reagent.consumed,
                reagent.produced,
                heat.inflow,
                heat.produced,
                signal.inflow,
                signal.produced,
                signal.consumed,
                step,
                0.0,  # the interval: set below
            ]
        )
        stepped = (content_new, theta_new, solvent, sigma_new, totals + moved)
        reads = self.element_reads(stepped, weights)
        interval = self._next_interval_after(state, reads, step, sites)
        return (*stepped[:4], stepped[4].at[INTERVAL].set(interval), *reads)

    def _next_interval_after(self, state: tuple, reads: tuple, step, sites) -> jax.Array:
        """The interval after a box step of ``step`` that brought the elements' ``reads``
        (the fixed ``interval`` unless :attr:`adaptive`)."""
        if not self.adaptive:
            return self.interval
        change = jnp.max(
            jnp.stack(
                [
                    jnp.max(jnp.where(site.element_mask, jnp.abs(new - old), 0.0))
                    for site, new, old in zip(sites, reads, state[5:], strict=True)
                ]
            )
        )
        return self.next_interval(state[4][INTERVAL], step, change)


def state_totals(state: tuple) -> dict[str, float]:
    """The running totals of a chemistry state by name (:data:`TOTALS`)."""
    return {name: float(value) for name, value in zip(TOTALS, state[4], strict=True)}


def contents(stimulus: Chemistry, state: tuple) -> dict[str, float]:
    """What the box holds now: reagent (sum c V), heat (sum theta V, K Delta0^3) and signal."""
    content, theta, _, sigma = state[:4]
    volume = float(stimulus.box.cell_volume)
    return {
        "reagent": volume * float(jnp.sum(content)),
        "heat": volume * float(jnp.sum(theta)),
        "signal": volume * float(jnp.sum(sigma)),
    }


def cell_fields(stimulus: Chemistry, state: tuple) -> dict[str, jax.Array]:
    """The box's cell fields of a state, each (nx, ny, nz): ``reagent`` (in the solvent,
    c/s), ``heating`` (theta, K), ``polymer`` (phi of the cells) and, with a signal,
    ``signal`` (in the solvent)."""
    content, theta, solvent, sigma = state[:4]
    fields = {chem.REAGENT: content / solvent, chem.HEATING: theta, "polymer": 1.0 - solvent}
    if stimulus.with_signal:
        fields[chem.SIGNAL] = sigma / solvent
    return fields


def face_conditions(specs) -> solution.FaceConditions:
    """FaceConditions from six (value, resistance) pairs in the order of
    :data:`gelbots.solution.FACES`."""
    values, resistances = zip(*specs, strict=True)
    return solution.FaceConditions(
        jnp.asarray(values, dtype=float), jnp.asarray(resistances, dtype=float)
    )


def chemistry_stimulus(
    box: solution.SolutionBox,
    world,
    *,
    reagent_faces: solution.FaceConditions,
    heat_faces: solution.FaceConditions,
    signal_faces: solution.FaceConditions | None = None,
    loading=None,
    release=None,
    feed=None,
    diffusivity: float = chem.DIFFUSIVITY,
    thermal_diffusivity: float = chem.THERMAL_DIFFUSIVITY,
    rate: float = 0.0,
    activation_energy: float = chem.ACTIVATION_ENERGY,
    reference_temperature: float = chem.REFERENCE_TEMPERATURE,
    heat_rise: float = 0.0,
    signal_diffusivity: float = chem.DIFFUSIVITY,
    signal_decay: float = 0.0,
    chi_signal: float = 0.0,
    initial_reagent: float = 1.0,
    interval: float = 1.0,
    max_interval: float | None = None,
    change_tol: float = 0.01,
    tol: float = 1e-4,
    maxiter: int = 200,
) -> Chemistry:
    """A :class:`Chemistry` stimulus for the gels of a world.

    Parameters
    ----------
    box : gelbots.solution.SolutionBox
    world : gelbots.lattice.World
        The gels (their phi0 per element and masks) and regions.
    reagent_faces, heat_faces, signal_faces : FaceConditions
        (:func:`face_conditions`; signal default: held at 0 on every face).
    loading, release : sequence of arrays (Nx, Ny, Nz), optional
        Per gel: catalyst loading (default 1 everywhere) and signal release rate per unit
        polymer, 1/tau0 (default none: no signal solved).
    feed : mapping of str to float, optional
        Reagent fed per world region at the start, per Delta0^3 of undeformed element and
        tau0 (default none; protocol steps switch it, :meth:`Chemistry.with_feed`).
    max_interval : float, optional
        Longest time between two box steps, tau0 (default ``interval``: a fixed interval).
    Other parameters as in :class:`Chemistry`.
    """
    gels = world.gels
    masks = [jnp.asarray(g.element_mask) for g in gels]
    phi0 = tuple(
        jnp.where(m, jnp.asarray(g.fields.phi0, dtype=float), 0.0)
        for g, m in zip(gels, masks, strict=True)
    )
    if loading is None:
        loading = [jnp.ones(m.shape) for m in masks]
    with_signal = release is not None
    if release is None:
        release = [jnp.zeros(m.shape) for m in masks]
    if signal_faces is None:
        signal_faces = face_conditions([(0.0, 0.0)] * 6)

    def scalar(value):
        return jnp.asarray(float(value))

    return Chemistry(
        reagent=solution.box_solver(box, reagent_faces, diffusivity),
        heat=solution.box_solver(box, heat_faces, thermal_diffusivity),
        signal=solution.box_solver(box, signal_faces, signal_diffusivity),
        rate=scalar(rate),
        activation_energy=scalar(activation_energy),
        reference_temperature=scalar(reference_temperature),
        heat_rise=scalar(heat_rise),
        signal_decay=scalar(signal_decay),
        chi_signal=scalar(chi_signal),
        initial_reagent=scalar(initial_reagent),
        interval=scalar(interval),
        max_interval=scalar(interval if max_interval is None else max_interval),
        adaptive=max_interval is not None and max_interval > interval,
        change_tol=scalar(change_tol),
        phi0=phi0,
        loading=tuple(jnp.asarray(a, dtype=float) for a in loading),
        release=tuple(jnp.asarray(a, dtype=float) for a in release),
        feed=jnp.zeros(len(world.region_names)),
        region_names=tuple(world.region_names),
        with_signal=with_signal,
        tol=tol,
        maxiter=maxiter,
    ).with_feed(feed or {})


__all__ = [
    "CHEMISTRY",
    "CHEMISTRY_FIELDS",
    "TOTALS",
    "Chemistry",
    "cell_fields",
    "chemistry_stimulus",
    "contents",
    "face_conditions",
    "state_totals",
]
