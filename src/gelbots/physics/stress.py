"""Elastic stress of the gel network with finite extensibility and loops (report eqs. 7-11).

The Cauchy stress of a homogeneously deformed gel is (report eq. 7, docs/model.md eq. 2.7)

    sigma = c0 (phi/phi0) zeta_eff B - [c0 zeta0_eff phi/(2 phi0) + pi_FH(phi)] I,

with B the Finger tensor, phi = phi0/J, J = lambda1 lambda2 lambda3, and

* neo-Hookean strands (report eq. 9, docs/model.md 2.5): zeta_eff = zeta0_eff = 1;
* FJC strands of n segments (report eq. 10, docs/model.md 2.6): zeta_eff = zeta(lam_bar/sqrt(n)),
  zeta0_eff = zeta(1/sqrt(n)), lam_bar = sqrt(I1/3);
* strands with loops (report eq. 11, docs/model.md 6.4 with §6.1 and §6.9): a mixture of folded
  (n segments), unfolded (n + l segments) and plain (n_plain segments) strands, weighted by the
  loop fraction f_L and the unfolded fraction p_U.

Stresses and pressures are in kT/v0. Every function accepts numpy arrays (numpy out, fast for
root finding) or JAX arrays / tracers (JAX out, differentiable), in float64. The material
(:class:`~gelbots.physics.material.GelMaterial`) enters as static Python floats.

Sign convention: sigma > 0 is tension. A gel whose isotropic stress is positive shrinks, so a
free-swelling equilibrium lam is stable when d sigma / d lam > 0 there.
"""

from __future__ import annotations

import math

from gelbots.physics._xp import array_namespace
from gelbots.physics.chains import unfolded_fraction_steady
from gelbots.physics.flory_huggins import mixing_free_energy, osmotic_pressure
from gelbots.physics.langevin import fjc_strand_free_energy, zeta
from gelbots.physics.material import GelMaterial

# A strand population whose weight is below this is left out of the mixture, so that a
# diverging zeta of a (nearly) absent folded strand cannot turn 0 * inf into NaN (docs/model.md §6.9).
NEGLIGIBLE_WEIGHT = 1e-14


def strand_extension_limit(material: GelMaterial) -> float:
    """Largest mean stretch lam_bar the network can reach (all strands with weight > 0).

    Folded strands need lam_bar < sqrt(n), but they unfold (p_U -> 1) before that, so the limit
    is set by the unfolded strand: sqrt(n + l) (report-literal) or (n + l)/sqrt(n)
    (shared-end-to-end, R = lam_bar sqrt(n) b < (n + l) b), and by the plain strands
    sqrt(n_plain) when f_L < 1.

    Parameters
    ----------
    material : GelMaterial
        The gel.

    Returns
    -------
    float
        lam_bar limit (dimensionless); ``math.inf`` for neo-Hookean strands.
    """
    n = material.n
    if math.isinf(n):
        return math.inf
    f_l = material.loop_fraction
    limits = []
    if f_l > 0:
        if material.l > 0:
            if material.strand_model == "report-literal":
                limits.append(math.sqrt(n + material.l))
            else:
                limits.append((n + material.l) / math.sqrt(n))
        else:
            limits.append(math.sqrt(n))
    if f_l < 1:
        limits.append(math.sqrt(material.plain_segments))
    return min(limits)


def _weighted_zeta(weight, x, xp):
    """weight * zeta(x), 0 where the weight is negligible, +inf where x >= 1 (weight > 0)."""
    present = weight > NEGLIGIBLE_WEIGHT
    extensible = x < 1.0
    z = zeta(xp.where(extensible, x, 0.5))
    term = xp.where(present, weight * z, 0.0)
    return xp.where(present & ~extensible, xp.inf, term)


def steady_unfolded_fraction(lam_bar, material: GelMaterial):
    """Steady-state unfolded fraction p_U(lam_bar) of the looped strands (report eq. 6).

    Delegates to :func:`gelbots.physics.chains.unfolded_fraction_steady` with R = lam_bar
    sqrt(n) b. Beyond the folded strand's full extension (lam_bar >= sqrt(n)) a folded strand
    cannot exist and p_U = 1. For a material without loops p_U = 0.

    Parameters
    ----------
    lam_bar : array_like
        Mean chain stretch sqrt(I1/3), any shape, > 0.
    material : GelMaterial
        The gel (n, l, gamma_over_b, kappa, density_model, closure_model are used).

    Returns
    -------
    array
        p_U in [0, 1], same shape.
    """
    xp = array_namespace(lam_bar)
    lam_bar = xp.asarray(lam_bar, dtype=float)
    if not material.has_loops:
        return xp.zeros_like(lam_bar)
    lam_full = math.sqrt(material.n)
    folded_possible = lam_bar < lam_full
    lam_safe = xp.where(folded_possible, lam_bar, 0.5 * lam_full)
    p_u = unfolded_fraction_steady(
        lam_safe,
        material.n,
        material.l,
        material.gamma_over_b,
        material.kappa,
        density_model=material.density_model,
        closure_model=material.closure_model,
    )
    return xp.where(folded_possible, p_u, 1.0)


def effective_zeta(lam_bar, material: GelMaterial, p_u=None):
    """Effective finite-extensibility factors (zeta_eff, zeta0_eff) of the strand mixture.

    docs/model.md §6.9 generalised to a loop fraction f_L (§6.1):

        zeta_eff  = f_L [p_U zeta_U + (1 - p_U) zeta(lam_bar/sqrt(n))] + (1 - f_L) zeta(lam_bar/sqrt(N_p))
        zeta0_eff = f_L [p_U zeta0_U + (1 - p_U) zeta(1/sqrt(n))]       + (1 - f_L) zeta(1/sqrt(N_p))

    with N_p = n_plain and, for the unfolded strand of n + l segments (docs/model.md §6.8),

    * report-literal (variant A): zeta_U = zeta(lam_bar/sqrt(n+l)), zeta0_U = zeta(1/sqrt(n+l));
    * shared-end-to-end (variant B, R = lam_bar sqrt(n) b shared with the folded strand):
      zeta_U = n/(n+l) zeta(lam_bar sqrt(n)/(n+l)), zeta0_U = zeta(1/sqrt(n)).

    Special cases: n = inf gives (1, 1) (neo-Hookean, report eq. 9); l = 0 gives
    zeta(lam_bar/sqrt(n)), zeta(1/sqrt(n)) (report eq. 10). A population whose weight is below
    1e-14 is skipped; a present population stretched to x >= 1 gives +inf.

    Parameters
    ----------
    lam_bar : array_like
        Mean chain stretch sqrt(I1/3) (dimensionless), any shape, > 0.
    material : GelMaterial
        The gel.
    p_u : array_like or None
        Unfolded fraction p_U in [0, 1], broadcastable with ``lam_bar``; None means the steady
        state p_U(lam_bar) of report eq. 6 (:func:`steady_unfolded_fraction`). Ignored without
        loops.

    Returns
    -------
    zeta_eff, zeta0_eff : array
        Dimensionless, broadcast shape of ``lam_bar`` and ``p_u``.
    """
    xp = array_namespace(lam_bar, p_u)
    lam_bar = xp.asarray(lam_bar, dtype=float)
    n = material.n
    f_l = material.loop_fraction
    if math.isinf(n):  # Gaussian strands, report eq. 9
        ones = xp.ones_like(lam_bar)
        return ones, ones
    l = material.l
    if material.has_loops:
        if p_u is None:
            p_u = steady_unfolded_fraction(lam_bar, material)
        p_u = xp.asarray(p_u, dtype=float)
    else:
        p_u = xp.zeros_like(lam_bar)
    w_unfolded = f_l * p_u if material.has_loops else 0.0 * p_u
    w_folded = f_l * (1.0 - p_u)
    w_plain = 1.0 - f_l
    zeta0_n = float(zeta(1.0 / math.sqrt(n)))

    # folded strands (and all looped strands when l = 0): n segments, report eq. 10
    zeta_eff = _weighted_zeta(w_folded, lam_bar / math.sqrt(n), xp)
    zeta0_eff = w_folded * zeta0_n
    if material.has_loops:
        if material.strand_model == "report-literal":
            x_u = lam_bar / math.sqrt(n + l)
            zeta_eff = zeta_eff + _weighted_zeta(w_unfolded, x_u, xp)
            zeta0_eff = zeta0_eff + w_unfolded * float(zeta(1.0 / math.sqrt(n + l)))
        else:
            x_u = lam_bar * math.sqrt(n) / (n + l)
            zeta_eff = zeta_eff + (n / (n + l)) * _weighted_zeta(w_unfolded, x_u, xp)
            zeta0_eff = zeta0_eff + w_unfolded * zeta0_n
    if w_plain > 0:
        n_p = material.plain_segments
        zeta_eff = zeta_eff + _weighted_zeta(w_plain, lam_bar / math.sqrt(n_p), xp)
        zeta0_eff = zeta0_eff + w_plain * float(zeta(1.0 / math.sqrt(n_p)))
    shape = xp.broadcast_shapes(xp.shape(lam_bar), xp.shape(p_u))
    return xp.broadcast_to(zeta_eff, shape), xp.broadcast_to(zeta0_eff, shape)


def principal_stress(stretches, material: GelMaterial, temperature_c, p_u=None):
    """Principal Cauchy stresses of a gel under a diagonal stretch (report eqs. 7-11).

        sigma_i = c0 (phi/phi0) zeta_eff lam_i^2 - c0 zeta0_eff phi/(2 phi0) - pi_FH(phi),
        phi = phi0/(lam1 lam2 lam3),  lam_bar = sqrt((lam1^2 + lam2^2 + lam3^2)/3)

    (docs/model.md eqs. 2.4-2.7 and 6.4; zeta_eff, zeta0_eff from :func:`effective_zeta`).

    Parameters
    ----------
    stretches : array_like
        Principal stretches relative to the as-prepared state, shape (..., 3), > 0.
    material : GelMaterial
        The gel.
    temperature_c : array_like
        Temperature in °C, broadcastable with ``stretches[..., 0]``.
    p_u : array_like or None
        Unfolded fraction, broadcastable with ``stretches[..., 0]``; None = steady state.

    Returns
    -------
    array
        Principal stresses in kT/v0, shape (..., 3) (broadcast). Tension is positive.
    """
    xp = array_namespace(stretches, temperature_c, p_u)
    lam = xp.asarray(stretches, dtype=float)
    if lam.shape[-1:] != (3,):
        raise ValueError(f"stretches must have shape (..., 3), got {lam.shape}")
    lam_sq = lam * lam
    lam_bar = xp.sqrt(xp.sum(lam_sq, axis=-1) / 3.0)
    phi = material.phi0 / xp.prod(lam, axis=-1)
    zeta_eff, zeta0_eff = effective_zeta(lam_bar, material, p_u)
    ratio = phi / material.phi0
    # eq. (7) with eqs. (8)-(11): sigma = c0 (phi/phi0) zeta_eff B - P I
    pressure = material.c0 * zeta0_eff * ratio / 2.0 + osmotic_pressure(
        phi, temperature_c, material.chi1
    )
    return (material.c0 * ratio * zeta_eff)[..., None] * lam_sq - pressure[..., None]


def elastic_isotropic_stress(lam, material: GelMaterial, p_u=None):
    """Elastic part of the isotropic stress at lam1 = lam2 = lam3 = lam (lam_bar = lam).

        sigma_el = c0 (phi/phi0) zeta_eff lam^2 - c0 zeta0_eff phi/(2 phi0),  phi = phi0/lam^3

    (docs/model.md §9.1). Independent of temperature; the free-swelling residual subtracts pi_FH.

    Parameters
    ----------
    lam : array_like
        Isotropic stretch, any shape, > 0.
    material : GelMaterial
        The gel.
    p_u : array_like or None
        Unfolded fraction, broadcastable with ``lam``; None = steady state.

    Returns
    -------
    array
        sigma_el in kT/v0, broadcast shape.
    """
    xp = array_namespace(lam, p_u)
    lam = xp.asarray(lam, dtype=float)
    zeta_eff, zeta0_eff = effective_zeta(lam, material, p_u)
    ratio = 1.0 / lam**3  # phi/phi0
    return material.c0 * ratio * (zeta_eff * lam * lam - 0.5 * zeta0_eff)


def free_swelling_residual(lam, material: GelMaterial, temperature_c, p_u=None):
    """Isotropic stress of a freely swelling gel, zero at equilibrium (docs/model.md §9.1).

        sigma(lam) = c0 (phi/phi0) zeta_eff lam^2 - c0 zeta0_eff phi/(2 phi0) - pi_FH(phi),
        phi = phi0/lam^3

    sigma -> -inf as phi -> 1 (osmotic pressure) and sigma > 0 for large lam, so equilibria
    with d sigma/d lam > 0 are stable (a tensile gel shrinks).

    Parameters
    ----------
    lam : array_like
        Isotropic stretch relative to the as-prepared state, > 0.
    material : GelMaterial
        The gel.
    temperature_c : array_like
        Temperature in °C, broadcastable with ``lam``.
    p_u : array_like or None
        Unfolded fraction, broadcastable with ``lam``; None = steady state.

    Returns
    -------
    array
        sigma in kT/v0, broadcast shape.
    """
    xp = array_namespace(lam, temperature_c, p_u)
    lam = xp.asarray(lam, dtype=float)
    phi = material.phi0 / lam**3
    return elastic_isotropic_stress(lam, material, p_u) - osmotic_pressure(
        phi, temperature_c, material.chi1
    )


def energy_density(stretches, material: GelMaterial, temperature_c, p_u=None):
    """Free energy per unit reference volume W (docs/model.md eqs. 2.2-2.3), for a frozen p_U.

        W = W_el + J f_FH(phi0/J),
        W_el(neo-Hookean) = (c0/2)(I1 - 3 - ln J)
        W_el(N-segment FJC strand) = c0 w_N(x) - (c0 zeta0/2) ln J,
            w_N(x) = N [x beta - ln(sinh(beta)/beta)], beta = L^-1(x)

    with x = lam_bar/sqrt(N) (x = lam_bar sqrt(n)/(n+l) for the unfolded strand of the
    shared-end-to-end model), mixed with the weights of :func:`effective_zeta`. FJC energies
    are zero at zero extension, not at the reference state (constants drop out of every
    comparison at fixed material). sigma_i = (lam_i/J) dW/dlam_i reproduces
    :func:`principal_stress` for the same p_U.

    With loops the steady-state stress is not the gradient of an energy (docs/model.md §6.9), so a
    p_U must be given then.

    Parameters
    ----------
    stretches : array_like
        Principal stretches, shape (..., 3), > 0.
    material : GelMaterial
        The gel.
    temperature_c : array_like
        Temperature in °C, broadcastable with ``stretches[..., 0]``.
    p_u : array_like or None
        Frozen unfolded fraction; required when the material has loops.

    Returns
    -------
    array
        W in kT/v0, shape ``stretches.shape[:-1]``; +inf beyond full extension.
    """
    xp = array_namespace(stretches, temperature_c, p_u)
    lam = xp.asarray(stretches, dtype=float)
    if lam.shape[-1:] != (3,):
        raise ValueError(f"stretches must have shape (..., 3), got {lam.shape}")
    if material.has_loops and p_u is None:
        raise ValueError(
            "p_u must be given for a material with loops: the steady-state stress has no energy"
        )
    c0 = material.c0
    i1 = xp.sum(lam * lam, axis=-1)
    j = xp.prod(lam, axis=-1)
    phi = material.phi0 / j
    mixing = j * mixing_free_energy(phi, temperature_c, material.chi1)
    n = material.n
    if math.isinf(n):
        return 0.5 * c0 * (i1 - 3.0 - xp.log(j)) + mixing  # eq. (2.2), neo-Hookean
    lam_bar = xp.sqrt(i1 / 3.0)
    f_l = material.loop_fraction
    l = material.l
    if material.has_loops:
        p_u = xp.asarray(p_u, dtype=float)
        w_unfolded = f_l * p_u
    else:
        p_u = xp.zeros_like(lam_bar)
        w_unfolded = 0.0 * p_u
    w_folded = f_l * (1.0 - p_u)
    w_plain = 1.0 - f_l
    zeta0_n = float(zeta(1.0 / math.sqrt(n)))

    def strand(weight, x, segments):
        present = weight > NEGLIGIBLE_WEIGHT
        extensible = x < 1.0
        w = fjc_strand_free_energy(xp.where(extensible, x, 0.5), segments)
        term = xp.where(present, weight * w, 0.0)
        return xp.where(present & ~extensible, xp.inf, term)

    strands = strand(w_folded, lam_bar / math.sqrt(n), n)
    zeta0_eff = w_folded * zeta0_n
    if material.has_loops:
        if material.strand_model == "report-literal":
            strands = strands + strand(w_unfolded, lam_bar / math.sqrt(n + l), n + l)
            zeta0_eff = zeta0_eff + w_unfolded * float(zeta(1.0 / math.sqrt(n + l)))
        else:
            strands = strands + strand(w_unfolded, lam_bar * math.sqrt(n) / (n + l), n + l)
            zeta0_eff = zeta0_eff + w_unfolded * zeta0_n
    if w_plain > 0:
        n_p = material.plain_segments
        strands = strands + strand(w_plain, lam_bar / math.sqrt(n_p), n_p)
        zeta0_eff = zeta0_eff + w_plain * float(zeta(1.0 / math.sqrt(n_p)))
    return c0 * strands - 0.5 * c0 * zeta0_eff * xp.log(j) + mixing  # eq. (2.2), FJC


__all__ = [
    "NEGLIGIBLE_WEIGHT",
    "effective_zeta",
    "elastic_isotropic_stress",
    "energy_density",
    "free_swelling_residual",
    "principal_stress",
    "steady_unfolded_fraction",
    "strand_extension_limit",
]
