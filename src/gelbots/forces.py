"""Element free energy and node forces of the gLSM (docs/model.md §4.3-4.4, §6.9).

Element energy (V0 = Delta0^3 = 1; energies in (kT/v0) Delta0^3, forces in (kT/v0) Delta0^2):

    U_m = V0 W_s(I1) - V0 (c0 zeta0_eff / 2) ln J + V f_FH(phi, T)             (docs/model.md §4.3)

with J = V/V0, phi = phi0 V0/V, f_FH the mixing energy per current volume (docs/model.md eq. 2.3)
and the strand energy per reference volume W_s written so that dW_s/dI1 = (c0/2) zeta_eff:

* neo-Hookean (n = inf): W_s = (c0/2)(I1 - 3) (docs/model.md eq. 2.2);
* FJC strands: W_s = c0 sum_pop weight_pop w(x_pop, N_pop), w(x, N) = N [x beta - ln(sinh
  beta/beta)], beta = L^-1(x), over the populations (docs/model.md §6.1, §6.8, eq. 6.4):
    folded     weight f_L (1 - p_U),  N = n,        x = lam_bar / sqrt(n)
    unfolded   weight f_L p_U,        N = n + l,    x = lam_bar / sqrt(n + l)    (report-literal)
                                                    x = lam_bar sqrt(n) / (n + l) (shared-end-to-end)
    plain      weight 1 - f_L,        N = n_plain,  x = lam_bar / sqrt(n_plain)
  with lam_bar = sqrt(I1/3). dw/dI1 = (c0/2) zeta(x) for x = lam_bar/sqrt(N), and
  (c0/2) [n/(n+l)] zeta(x) for the shared-end-to-end unfolded strand (docs/model.md §6.8).
  zeta0_eff = sum_pop weight_pop zeta0_pop (docs/model.md §6.9; the unfolded zeta0 is zeta(n^-1/2)
  in the shared-end-to-end model).

p_U enters with its gradient stopped (held fixed while differentiating), which gives exactly the
stress of report eq. 11: F = -dU/dr with p_U frozen (docs/model.md §6.9). The forces are

    F_p(m) = -V0 (c0/2) zeta_eff dI1/dr_p + P_eff dV/dr_p,
    P_eff = pi_FH(phi, T) + c0 zeta0_eff phi / (2 phi0)                    (docs/model.md eqs. 4.1-4.2)

computed either by hand in the Walsh basis of :mod:`gelbots.kinematics` (``gel_forces``, the
fast path) or by ``jax.grad`` of the total energy (``autodiff_forces``); the two agree to
round-off. Inactive elements are given safe values (V = 1, I1 = 3) and contribute nothing, so no
NaN reaches values or gradients.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np

from gelbots import kinematics as kin
from gelbots import tables
from gelbots.physics.chains import unfolded_fraction_steady, unfolded_fraction_update
from gelbots.physics.flory_huggins import (
    chi_zero,
    mixing_free_energy_chi,
    osmotic_pressure_chi,
    osmotic_pressure_derivative_chi,
)
from gelbots.physics.langevin import fjc_strand_free_energy, zeta

# A strand population below this weight is left out (docs/model.md §6.9: skip the folded term when
# 1 - p_U < 1e-14).
NEGLIGIBLE_WEIGHT = 1e-14
# Relative extensions are clamped below this inside the energy (docs/model.md §6.9); reaching it in a
# present population is a failure of the step (engine guard).
EXTENSION_LIMIT = 1.0 - 1e-9
# Stand-in segment numbers where a formula is not used (neo-Hookean / loop-free elements).
_SAFE_SEGMENTS = 4.0


@dataclass(frozen=True)
class ElasticModel:
    """Static (jit-time) description of the strand model of a world.

    Attributes
    ----------
    strand_model : {"shared-end-to-end", "report-literal"}
        Unfolded-strand variant (docs/model.md §6.8).
    density_model, closure_model : str
        Chain statistics for p_U (docs/model.md §6.4-6.5).
    has_gaussian, has_fjc, has_loops, has_plain : bool
        Whether any element has neo-Hookean strands, FJC strands, loops, or loop-free strands
        next to looped ones (f_L < 1); absent populations are not computed.
    exact_segments : tuple (n, l) or None
        Integer (n, l) of the looped strands for the "exact" chain models.
    loop_materials : tuple of (n, l, gamma_over_b, kappa)
        The distinct loop materials, in the order of their p_U tables.
    use_tables : bool
        Steady p_U and zeta from the interpolation tables of :mod:`gelbots.tables` (fast,
        about 1e-12 accurate) instead of the direct evaluation.
    """

    strand_model: str = "shared-end-to-end"
    density_model: str = "saddle"
    closure_model: str = "gaussian"
    has_gaussian: bool = True
    has_fjc: bool = False
    has_loops: bool = False
    has_plain: bool = False
    exact_segments: tuple[int, int] | None = None
    loop_materials: tuple[tuple[float, float, float, float], ...] = ()
    use_tables: bool = True


def elastic_model(world, use_tables: bool = True) -> ElasticModel:
    """The :class:`ElasticModel` of a :class:`~gelbots.lattice.World`.

    Parameters
    ----------
    world : World
    use_tables : bool
        Interpolate the steady p_U and zeta (default) or evaluate them directly.
    """
    materials = world.materials
    loop_materials = tuple(
        dict.fromkeys((m.n, m.l, m.gamma_over_b, m.kappa) for m in materials if m.has_loops)
    )
    return ElasticModel(
        strand_model=world.strand_model,
        density_model=world.density_model,
        closure_model=world.closure_model,
        has_gaussian=world.has_gaussian,
        has_fjc=world.has_fjc,
        has_loops=world.has_loops,
        has_plain=any(math.isfinite(m.n) and m.loop_fraction < 1.0 for m in materials),
        exact_segments=world.exact_segments,
        loop_materials=loop_materials,
        use_tables=use_tables,
    )


# ---------------------------------------------------------------------------------------------
# Strand populations and p_U


def _is_fjc(fields):
    return jnp.isfinite(fields.n)


def _has_loop(fields):
    return _is_fjc(fields) & (fields.l > 0.0) & (fields.loop_fraction > 0.0)


def _loop_arguments(lam_bar, fields, model: ElasticModel):
    """Safe (lam_bar, n, l) for the chain functions, and where a folded strand can exist."""
    loop = _has_loop(fields)
    if model.exact_segments is not None:
        n, l = model.exact_segments
        lam_full = math.sqrt(n)
    else:
        n = jnp.where(loop, fields.n, _SAFE_SEGMENTS)
        l = jnp.where(loop, fields.l, _SAFE_SEGMENTS)
        lam_full = jnp.sqrt(n)
    folded_possible = lam_bar < lam_full
    return jnp.where(folded_possible, lam_bar, 0.5 * lam_full), n, l, loop, folded_possible


def steady_unfolded_fraction(lam_bar, fields, model: ElasticModel):
    """Steady unfolded fraction p_U(lam_bar) of every element (report eq. 6, docs/model.md eq. 6.1).

    Parameters
    ----------
    lam_bar : array, shape (Nx, Ny, Nz)
        Mean chain stretch sqrt(I1/3).
    fields : ElementFields
        Element materials.
    model : ElasticModel
        Static model choices.

    Returns
    -------
    array, shape (Nx, Ny, Nz)
        p_U in [0, 1]; 1 beyond the folded strand's full extension (lam_bar >= sqrt(n)),
        0 in elements without loops.
    """
    if not model.has_loops:
        return jnp.zeros_like(lam_bar)
    lam, n, l, loop, folded_possible = _loop_arguments(lam_bar, fields, model)
    if model.use_tables:
        p_u = _tabulated_unfolded_fraction(lam, n, fields, model)
    else:
        p_u = unfolded_fraction_steady(
            lam,
            n,
            l,
            fields.gamma_over_b,
            fields.kappa,
            density_model=model.density_model,
            closure_model=model.closure_model,
        )
    return jnp.where(loop, jnp.where(folded_possible, p_u, 1.0), 0.0)


def _tabulated_unfolded_fraction(lam, n, fields, model: ElasticModel):
    """Steady p_U from the per-material tables of :mod:`gelbots.tables`, at x_n = lam/sqrt(n)."""
    coefficients = [
        tables.unfolded_fraction_table(*m, model.density_model, model.closure_model)
        for m in model.loop_materials
    ]
    row = None
    if len(coefficients) > 1:
        row = sum(
            k
            * ((fields.n == m[0]) & (fields.l == m[1]) & (fields.gamma_over_b == m[2]))
            * (fields.kappa == m[3])
            for k, m in enumerate(model.loop_materials)
        )
    return tables.interpolate(np.concatenate(coefficients, axis=1), lam / jnp.sqrt(n), row)


def kinetic_unfolded_fraction(p_u, lam_bar, dt, k_r0, fields, model: ElasticModel):
    """p_U after a step dt at frozen lam_bar, exact exponential update (report eq. 1, §6.2).

    Parameters
    ----------
    p_u : array, shape (Nx, Ny, Nz)
        Unfolded fraction at the start of the step.
    lam_bar : array, shape (Nx, Ny, Nz)
        Mean chain stretch held during the step.
    dt : scalar
        Step in tau0.
    k_r0 : scalar
        Zero-force rupture rate in 1/tau0.
    fields : ElementFields
    model : ElasticModel

    Returns
    -------
    array, shape (Nx, Ny, Nz)
        p_U(t + dt); 0 in elements without loops.
    """
    if not model.has_loops:
        return jnp.zeros_like(lam_bar)
    lam, n, l, loop, folded_possible = _loop_arguments(lam_bar, fields, model)
    updated = unfolded_fraction_update(
        p_u,
        lam,
        dt,
        n,
        l,
        fields.gamma_over_b,
        fields.kappa,
        k_r0,
        density_model=model.density_model,
        closure_model=model.closure_model,
    )
    return jnp.where(loop, jnp.where(folded_possible, updated, 1.0), 0.0)


def _populations(lam_bar, fields, p_u, model: ElasticModel):
    """(weight, x, segments, zeta0, k) of each FJC strand population (docs/model.md §6.9).

    x = s lam_bar with s = 1/sqrt(N), or sqrt(n)/(n+l) for the shared-end-to-end unfolded
    strand; k = N s^2 / 2 is the factor in dw/dI1 = k zeta(x) (1/2, or n/(2(n+l))).
    """
    fjc = _is_fjc(fields)
    n = jnp.where(fjc, fields.n, _SAFE_SEGMENTS)
    f_l = fields.loop_fraction
    populations = []
    if model.has_loops:
        p_u = jnp.where(_has_loop(fields), p_u, 0.0)
        l = fields.l
        folded = (f_l * (1.0 - p_u), lam_bar / jnp.sqrt(n), n, fields.zeta0_folded, 0.5)
        if model.strand_model == "report-literal":
            x_unfolded, k_unfolded = lam_bar / jnp.sqrt(n + l), 0.5
        else:
            x_unfolded, k_unfolded = lam_bar * jnp.sqrt(n) / (n + l), 0.5 * n / (n + l)
        unfolded = (f_l * p_u, x_unfolded, n + l, fields.zeta0_unfolded, k_unfolded)
        populations += [folded, unfolded]
    else:
        populations.append((f_l, lam_bar / jnp.sqrt(n), n, fields.zeta0_folded, 0.5))
    if model.has_plain:
        n_plain = jnp.where(fjc, fields.n_plain, _SAFE_SEGMENTS)
        populations.append(
            (1.0 - f_l, lam_bar / jnp.sqrt(n_plain), n_plain, fields.zeta0_plain, 0.5)
        )
    return populations


def strand_energy_density(i1, fields, p_u, model: ElasticModel):
    """Strand (elastic) free energy per reference volume W_s(I1), kT/v0 (see module doc).

    Parameters
    ----------
    i1 : array, shape (Nx, Ny, Nz)
        First invariant (safe values in inactive elements).
    fields : ElementFields
    p_u : array, shape (Nx, Ny, Nz)
        Unfolded fraction (treated as a constant).
    model : ElasticModel

    Returns
    -------
    array, shape (Nx, Ny, Nz)
        W_s, with dW_s/dI1 = (c0/2) zeta_eff.
    """
    gaussian = 0.5 * fields.c0 * (i1 - 3.0)  # docs/model.md eq. (2.2)
    if not model.has_fjc:
        return gaussian
    lam_bar = kin.mean_stretch(i1)
    total = 0.0
    for weight, x, segments, _, _ in _populations(lam_bar, fields, p_u, model):
        present = weight > NEGLIGIBLE_WEIGHT
        w = fjc_strand_free_energy(jnp.minimum(x, EXTENSION_LIMIT), segments)
        total = total + jnp.where(present, weight * w, 0.0)
    fjc = fields.c0 * total  # docs/model.md eq. (2.2), FJC / eq. (6.4) mixture
    if not model.has_gaussian:
        return fjc
    return jnp.where(_is_fjc(fields), fjc, gaussian)


def strand_stiffness(i1, fields, p_u, model: ElasticModel):
    """dW_s/dI1 = (c0/2) zeta_eff of every element, in closed form (report eq. 11, §6.9).

    Equals the derivative of :func:`strand_energy_density` at fixed p_U:
    c0 sum_pop weight k zeta(x) (see :func:`_populations`), c0/2 for neo-Hookean elements.

    Parameters
    ----------
    i1 : array, shape (Nx, Ny, Nz)
    fields : ElementFields
    p_u : array, shape (Nx, Ny, Nz)
    model : ElasticModel

    Returns
    -------
    array, shape (Nx, Ny, Nz)
        In kT/v0.
    """
    gaussian = 0.5 * fields.c0
    if not model.has_fjc:
        return jnp.broadcast_to(gaussian, jnp.shape(i1))
    lam_bar = kin.mean_stretch(i1)
    zeta_function = tables.table_zeta if model.use_tables else zeta
    total = 0.0
    for weight, x, _, _, k in _populations(lam_bar, fields, p_u, model):
        present = weight > NEGLIGIBLE_WEIGHT
        factor = zeta_function(jnp.minimum(x, EXTENSION_LIMIT))
        total = total + jnp.where(present, weight * k * factor, 0.0)
    fjc = fields.c0 * total
    if not model.has_gaussian:
        return fjc
    return jnp.where(_is_fjc(fields), fjc, gaussian)


def reference_zeta(lam_bar, fields, p_u, model: ElasticModel):
    """zeta0_eff of every element: factor of the Flory ln J term (docs/model.md §6.9).

    Parameters
    ----------
    lam_bar, p_u : array, shape (Nx, Ny, Nz)
    fields : ElementFields
    model : ElasticModel

    Returns
    -------
    array, shape (Nx, Ny, Nz)
        sum over populations of weight * zeta(N^-1/2) (1 for neo-Hookean elements).
    """
    if not model.has_fjc:
        return jnp.ones_like(lam_bar)
    total = 0.0
    for weight, _, _, zeta0, _ in _populations(lam_bar, fields, p_u, model):
        total = total + jnp.where(weight > NEGLIGIBLE_WEIGHT, weight * zeta0, 0.0)
    return jnp.where(_is_fjc(fields), total, 1.0)


def max_extension(lam_bar, fields, p_u, model: ElasticModel):
    """Largest relative extension x of a present strand population, per element (guards).

    Returns
    -------
    array, shape (Nx, Ny, Nz)
        max x over populations with weight > 1e-14 (0 for neo-Hookean elements).
    """
    if not model.has_fjc:
        return jnp.zeros_like(lam_bar)
    largest = jnp.zeros_like(lam_bar)
    for weight, x, _, _, _ in _populations(lam_bar, fields, p_u, model):
        largest = jnp.maximum(largest, jnp.where(weight > NEGLIGIBLE_WEIGHT, x, 0.0))
    return jnp.where(_is_fjc(fields), largest, 0.0)


# ---------------------------------------------------------------------------------------------
# Energy


def active_positions(positions, gel):
    """Node positions with inactive nodes put back at their reference positions.

    Inactive nodes carry no physics; substituting them keeps any value stored there (even NaN)
    out of the kinematics of neighbouring inactive elements and out of every gradient.

    Parameters
    ----------
    positions : array, shape (3, Nx+1, Ny+1, Nz+1)
    gel : Gel

    Returns
    -------
    array, same shape
    """
    return jnp.where(gel.node_mask, positions, gel.reference_positions)


def _safe(kinematics, mask):
    """Volume and I1 with safe values (1, 3) in inactive elements."""
    return jnp.where(mask, kinematics.volume, 1.0), jnp.where(mask, kinematics.i1, 3.0)


def element_energy(kinematics, gel, p_u, environment, model: ElasticModel):
    """Free energy U_m of every element (docs/model.md §4.3), (kT/v0) Delta0^3; 0 when inactive.

    Parameters
    ----------
    kinematics : ElementKinematics
        Of the gel's current positions.
    gel : Gel
    p_u : array, shape (Nx, Ny, Nz)
        Unfolded fraction; its gradient is stopped (report eq. 11).
    environment : mapping of str to array (Nx, Ny, Nz)
        The stimulus fields of the elements (:mod:`gelbots.stimuli`), read by the physics by
        name (chi0 of report eq. 8 from ``"temperature"``, °C).
    model : ElasticModel

    Returns
    -------
    array, shape (Nx, Ny, Nz)
    """
    fields = gel.fields
    mask = gel.element_mask
    volume, i1 = _safe(kinematics, mask)
    p_u = jax.lax.stop_gradient(p_u)
    zeta0 = reference_zeta(kin.mean_stretch(i1), fields, p_u, model)
    phi = kin.polymer_fraction(fields.phi0, volume)
    energy = (
        strand_energy_density(i1, fields, p_u, model)
        - 0.5 * fields.c0 * zeta0 * jnp.log(volume)
        + volume * mixing_free_energy_chi(phi, chi_zero(environment), fields.chi1)
    )  # docs/model.md §4.3
    return jnp.where(mask, energy, 0.0)


def gel_energy(positions, gel, p_u, environment, model: ElasticModel):
    """Total free energy of one gel, (kT/v0) Delta0^3.

    Parameters
    ----------
    positions : array, shape (3, Nx+1, Ny+1, Nz+1)
    gel : Gel
    p_u : array, shape (Nx, Ny, Nz)
    environment : mapping of str to array (Nx, Ny, Nz)
        Stimulus fields (see :func:`element_energy`).
    model : ElasticModel

    Returns
    -------
    scalar
    """
    kinematics = kin.element_kinematics(active_positions(positions, gel))
    return jnp.sum(element_energy(kinematics, gel, p_u, environment, model))


# ---------------------------------------------------------------------------------------------
# Forces


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class ElementResponse:
    """Per-element quantities of a force evaluation, arrays of shape (Nx, Ny, Nz).

    Attributes
    ----------
    volume : array
        V (1 in inactive elements).
    phi : array
        Polymer fraction phi0/V.
    lam_bar : array
        Mean chain stretch sqrt(I1/3).
    stiffness : array
        V0 dW_s/dI1 = (c0/2) zeta_eff (0 in inactive elements).
    zeta0 : array
        zeta0_eff.
    pressure : array
        P_eff = pi_FH + c0 zeta0_eff phi/(2 phi0) (0 in inactive elements).
    extension : array
        Largest relative strand extension of a present population.
    """

    volume: jax.Array
    phi: jax.Array
    lam_bar: jax.Array
    stiffness: jax.Array
    zeta0: jax.Array
    pressure: jax.Array
    extension: jax.Array


def element_response(kinematics, gel, p_u, environment, model: ElasticModel) -> ElementResponse:
    """Stiffness, pressure and state of every element (docs/model.md §4.4, §6.9).

    Parameters
    ----------
    kinematics : ElementKinematics
    gel : Gel
    p_u : array, shape (Nx, Ny, Nz)
    environment : mapping of str to array (Nx, Ny, Nz)
        Stimulus fields (see :func:`element_energy`).
    model : ElasticModel

    Returns
    -------
    ElementResponse
    """
    fields = gel.fields
    mask = gel.element_mask
    volume, i1 = _safe(kinematics, mask)
    lam_bar = kin.mean_stretch(i1)
    stiffness = strand_stiffness(i1, fields, p_u, model)
    zeta0 = reference_zeta(lam_bar, fields, p_u, model)
    phi = kin.polymer_fraction(fields.phi0, volume)
    pressure = osmotic_pressure_chi(
        phi, chi_zero(environment), fields.chi1
    ) + 0.5 * fields.c0 * zeta0 * (phi / fields.phi0)  # P_eff, docs/model.md eq. (4.2)
    return ElementResponse(
        volume=volume,
        phi=phi,
        lam_bar=lam_bar,
        stiffness=jnp.where(mask, stiffness, 0.0),
        zeta0=zeta0,
        pressure=jnp.where(mask, pressure, 0.0),
        extension=max_extension(lam_bar, fields, p_u, model),
    )


def diagonal_neighbours(p):
    """The 4 corners joined to corner p by a face or body diagonal (docs/model.md §4.2)."""
    a, b, c = p
    return ((1 - a, 1 - b, c), (1 - a, b, 1 - c), (a, 1 - b, 1 - c), (1 - a, 1 - b, 1 - c))


def corner_forces(positions, cofactors, stiffness, pressure) -> dict:
    """Force on every element corner, F_p(m) = -alpha dI1/dr_p + P_eff dV/dr_p (eqs. 4.1-4.2).

    In spring form: I1 = (1/12) sum over the 12 face and 4 body diagonals |r_p - r_q|^2
    (docs/model.md §4.2) gives dI1/dr_p = (1/6) sum_q (r_p - r_q) over the 4 diagonal neighbours q
    of p, and dV/dr_p = (1/4) sum_k s_k cof_k (docs/model.md eq. 4.2). Each corner then needs 5
    positions and the 3 cofactors, not the full Walsh transform.

    Parameters
    ----------
    positions : array, shape (3, Nx+1, Ny+1, Nz+1)
        Node positions the cofactors were computed from.
    cofactors : tuple of 3 arrays (3, Nx, Ny, Nz)
        :attr:`ElementKinematics.cofactors`.
    stiffness, pressure : array, shape (Nx, Ny, Nz)
        alpha = (c0/2) zeta_eff and P_eff (:class:`ElementResponse`).

    Returns
    -------
    dict (a, b, c) -> array (3, Nx, Ny, Nz)
    """
    corners = {p: kin.corner(positions, *p) for p in kin.CORNERS}
    spring = -stiffness / 6.0
    quarter_p = 0.25 * pressure
    volume_terms = [quarter_p * cof for cof in cofactors]
    forces = {}
    for p in kin.CORNERS:
        stretch = sum(corners[p] - corners[q] for q in diagonal_neighbours(p))
        volume = sum(t if s else -t for s, t in zip(p, volume_terms, strict=True))
        forces[p] = spring * stretch + volume
    return forces


def gel_forces(positions, gel, p_u, environment, model: ElasticModel):
    """Node forces of one gel, hand-written (docs/model.md eqs. 4.1-4.2), and element response.

    Parameters
    ----------
    positions : array, shape (3, Nx+1, Ny+1, Nz+1)
    gel : Gel
    p_u : array, shape (Nx, Ny, Nz)
    environment : mapping of str to array (Nx, Ny, Nz)
        Stimulus fields (see :func:`element_energy`).
    model : ElasticModel

    Returns
    -------
    forces : array, shape (3, Nx+1, Ny+1, Nz+1)
        -dU/dr with p_U frozen, (kT/v0) Delta0^2.
    response : ElementResponse
    """
    x = active_positions(positions, gel)
    kinematics = kin.element_kinematics(x)
    response = element_response(kinematics, gel, p_u, environment, model)
    corners = corner_forces(x, kinematics.cofactors, response.stiffness, response.pressure)
    return kin.assemble_corners(corners), response


def gel_forces_autodiff(positions, gel, p_u, environment, model: ElasticModel):
    """Node forces of one gel as -jax.grad of its energy (p_U frozen); reference path.

    Parameters and units as :func:`gel_forces`; returns only the forces.
    """
    return -jax.grad(gel_energy)(positions, gel, p_u, environment, model)


def pressure_derivative(response: ElementResponse, gel, environment):
    """dP_eff/dphi = dpi_FH/dphi + c0 zeta0_eff/(2 phi0) per element (docs/model.md §4.6).

    ``environment``: the elements' stimulus fields (see :func:`element_energy`).

    Returns
    -------
    array, shape (Nx, Ny, Nz)
        In kT/v0.
    """
    fields = gel.fields
    return (
        osmotic_pressure_derivative_chi(response.phi, chi_zero(environment), fields.chi1)
        + 0.5 * fields.c0 * response.zeta0 / fields.phi0
    )


# ---------------------------------------------------------------------------------------------
# Polymer-solvent drag


def mobility(phi, mobility0=1.0):
    """Lambda(phi) = Lambda0 (1 - phi) phi^(-3/2) (docs/model.md eq. 2.1/4.3), same shape as phi."""
    return mobility0 * (1.0 - phi) / (phi * jnp.sqrt(phi))


def node_drag(gel, volume_sum, phi_sum, mobility0=1.0):
    """Node drag Vbar_a / Lambda(phi_bar_a) (docs/model.md §4.5), 1 at inactive nodes.

    Parameters
    ----------
    gel : Gel
    volume_sum, phi_sum : array, shape (Nx+1, Ny+1, Nz+1)
        Sums over the active elements of each node of V and phi
        (:func:`gelbots.kinematics.assemble_uniform`); Vbar_a = volume_sum / 8 and phi_bar_a
        is the mean phi.
    mobility0 : float
        Lambda0 of :func:`mobility`.

    Returns
    -------
    array, shape (Nx+1, Ny+1, Nz+1)
        In (kT/v0) Delta0 tau0 per Delta0^2 (force per velocity).
    """
    count = jnp.maximum(gel.node_element_count, 1.0)
    phi_bar = jnp.where(gel.node_mask, phi_sum / count, 0.5)
    return jnp.where(gel.node_mask, volume_sum / 8.0 / mobility(phi_bar, mobility0), 1.0)
