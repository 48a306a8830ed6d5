"""Thermo-chemo-mechanical gels: a reagent consumed on catalytic sites fixed in the gel, the
reaction's heat, and a signal species (He et al., Nature 487, 214 (2012); docs/chemistry.md).

A reagent of concentration c (per unit *total* volume, units of the bath concentration) lives
in the solvent around and inside the gels; u = c / (1 - phi) is its concentration in the
solvent. Inside a gel it diffuses through the solvent only, outside with its free diffusivity D:

    dc/dt = div( D (1 - phi) grad( c / (1 - phi) ) ) - r              (chemistry eq. 1)

and is consumed on the catalyst, which is fixed on the network (its amount per element does
not change, so its density follows phi / phi0):

    r = k(T) c_cat c,   c_cat = a phi / phi0,                            (chemistry eq. 2)
    k(T) = k_ref exp( -E_a/R (1/T - 1/T_ref) )    (Arrhenius, T in K)     (chemistry eq. 3)

with a the catalyst loading of the element (1: fully loaded, 0: none). The reaction heats the
solution; with the heat capacity per volume of water everywhere (the gel is mostly water) the
temperature rise theta above the bath obeys

    dtheta/dt = div( alpha grad theta ) + Q r                             (chemistry eq. 4)

where alpha is the thermal diffusivity and Q = (-dH) / (rho c_p) the temperature rise per unit
of reagent consumed (K per bath concentration). The local temperature of an element is the
imposed (bath) temperature plus theta, and it is that temperature which chi0(T) reads:

    T_local = T_imposed + theta                                           (chemistry eq. 5)

A *signal* species sigma (per unit total volume) released by emitting gels at a constant rate
per unit of emitting polymer, diffusing like the reagent and decaying in the solvent at a rate
mu, shifts chi of every element it reaches (MODEL §10.6):

    dsigma/dt = div( D_s (1 - phi) grad( sigma/(1 - phi) ) ) + q e phi/phi0 - mu sigma
    chi0 -> chi0 + chi_s sigma / (1 - phi)                                (chemistry eq. 6)

(chi_s > 0: the signal makes gels shrink, < 0: swell).

Units: lengths in Delta0, time in tau0, temperatures in °C at the interfaces (K inside the
Arrhenius factor) and temperature differences in K; concentrations in units of the bath
concentration.
"""

from __future__ import annotations

from gelbots.physics._xp import array_namespace

#: Gas constant, J/(mol K).
GAS_CONSTANT = 8.314462618
#: T[K] = T[°C] + 273.15.
KELVIN_OFFSET = 273.15

#: Environment field: temperature rise above the imposed temperature from the reaction, K.
HEATING = "heating"
#: Environment field: reagent concentration in the solvent u = c/(1 - phi), bath units.
REAGENT = "reagent"
#: Environment field: chi0 shift chi_s sigma/(1 - phi) of the signal species.
SIGNAL_CHI = "signal_chi"
#: Environment field: signal concentration in the solvent sigma/(1 - phi), bath units.
SIGNAL = "signal"

# Defaults (docs/chemistry.md), dimensionless with tau0 = 11 s and Delta0 = 40 um (MODEL §1):
# a small molecule in water (1e-9 m^2/s) and water's thermal diffusivity (1.4e-7 m^2/s).
DIFFUSIVITY = 7.0  # Delta0^2/tau0
THERMAL_DIFFUSIVITY = 1000.0  # Delta0^2/tau0
ACTIVATION_ENERGY = 50e3  # J/mol, typical of catalysed decompositions (e.g. H2O2 on Pt)
REFERENCE_TEMPERATURE = 25.0  # °C


def arrhenius_factor(theta, reference_temperature_c, activation_energy):
    """k(T_ref + theta) / k(T_ref) (chemistry eq. 3).

    Parameters
    ----------
    theta : array_like
        Temperature above the reference, K, any shape.
    reference_temperature_c : float
        T_ref, °C.
    activation_energy : float
        E_a, J/mol (>= 0).

    Returns
    -------
    array
        The factor, dimensionless, shape of ``theta``; 1 at theta = 0.
    """
    xp = array_namespace(theta)
    t_ref = reference_temperature_c + KELVIN_OFFSET
    t = t_ref + xp.asarray(theta, dtype=float)
    return xp.exp(activation_energy / GAS_CONSTANT * (1.0 / t_ref - 1.0 / t))


def catalyst_density(loading, phi, phi0):
    """c_cat = a phi / phi0 (chemistry eq. 2): catalyst fixed on the network.

    Parameters
    ----------
    loading, phi, phi0 : array_like
        Catalyst loading a (1 = fully loaded at phi0), polymer fraction and its
        as-prepared value, broadcastable.

    Returns
    -------
    array
        Catalyst per unit volume, in units of a fully loaded gel at phi0.
    """
    return loading * phi / phi0


def reaction_rate(rate_ref, factor, catalyst, concentration):
    """r = k(T) c_cat c (chemistry eq. 2), per unit total volume and tau0.

    Parameters
    ----------
    rate_ref : float
        k_ref, 1/tau0 per unit catalyst, at T_ref.
    factor : array_like
        Arrhenius factor k(T)/k_ref (:func:`arrhenius_factor`).
    catalyst : array_like
        c_cat (:func:`catalyst_density`).
    concentration : array_like
        c, reagent per unit total volume.
    """
    return rate_ref * factor * catalyst * concentration


def gel_diffusivity(diffusivity, phi):
    """Effective diffusivity D (1 - phi) of chemistry eq. 1 (D where phi = 0), Delta0^2/tau0."""
    return diffusivity * (1.0 - phi)


def heat_release(heat_rise, rate):
    """Heating rate Q r of chemistry eq. 4, K/tau0 (Q = (-dH)/(rho c_p), K per unit consumed)."""
    return heat_rise * rate


def local_temperature(environment):
    """T_local = T_imposed + theta (chemistry eq. 5) of every element, °C.

    Parameters
    ----------
    environment : mapping of str to array
        Per-element fields: ``"temperature"`` (°C) and, with a chemistry stimulus,
        :data:`HEATING` (K).
    """
    temperature = environment["temperature"]
    if HEATING in environment:
        temperature = temperature + environment[HEATING]
    return temperature


def signal_chi(chi_signal, concentration):
    """chi0 shift chi_s sigma/(1 - phi) of chemistry eq. 6 (concentration in the solvent)."""
    return chi_signal * concentration


__all__ = [
    "ACTIVATION_ENERGY",
    "DIFFUSIVITY",
    "GAS_CONSTANT",
    "HEATING",
    "REAGENT",
    "REFERENCE_TEMPERATURE",
    "SIGNAL",
    "SIGNAL_CHI",
    "THERMAL_DIFFUSIVITY",
    "arrhenius_factor",
    "catalyst_density",
    "gel_diffusivity",
    "heat_release",
    "local_temperature",
    "reaction_rate",
    "signal_chi",
]
