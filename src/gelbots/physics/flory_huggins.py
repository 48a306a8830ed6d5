"""Flory-Huggins mixing for pNIPAAm in water (report eq. 8, docs/model.md §2.2-2.3 and §3).

The interaction parameter is chi(phi, T) = chi0(T) + chi1 phi with
chi0(T) = (dh - T ds) / (k_B T), and chi sits *inside* the osmotic pressure (Erman-Flory
convention):

    pi_FH(phi, T) = -[phi + ln(1 - phi) + chi(phi, T) phi^2]          (eq. 8 / docs/model.md 2.4)

Stresses and pressures are in units of kT/v0 (v0 = molecular volume of water). Temperatures
are in degrees Celsius at this interface and converted to kelvin inside chi0.
"""

from __future__ import annotations

from gelbots.physics._xp import array_namespace
from gelbots.physics.chemistry import SIGNAL_CHI, local_temperature
from gelbots.physics.light import PHOTO_CHI

BOLTZMANN = 1.380649e-23  # J/K
KELVIN_OFFSET = 273.15  # T[K] = T[°C] + 273.15

# pNIPAAm parameter set as used by Kuksenok & Balazs (Adv. Funct. Mater. 23, 4601 (2013)).
DELTA_H = -12.462e-21  # J per monomer unit
DELTA_S = -4.717e-23  # J/K per monomer unit
CHI1 = 0.518


def chi0(temperature_c):
    """Temperature part of chi: chi0(T) = (dh - T ds)/(k_B T) (docs/model.md eq. 3.1).

    Parameters
    ----------
    temperature_c : array_like
        Temperature in °C, any shape.

    Returns
    -------
    array
        chi0, dimensionless, same shape. chi0(15 °C) = 0.284, chi0(30 °C) = 0.439.
    """
    xp = array_namespace(temperature_c)
    t_kelvin = xp.asarray(temperature_c, dtype=float) + KELVIN_OFFSET
    return (DELTA_H - t_kelvin * DELTA_S) / (BOLTZMANN * t_kelvin)


def chi(phi, temperature_c, chi1=CHI1):
    """Concentration-dependent interaction parameter chi = chi0(T) + chi1 phi (docs/model.md eq. 3.1).

    Parameters
    ----------
    phi : array_like
        Polymer volume fraction, in (0, 1).
    temperature_c : array_like
        Temperature in °C, broadcastable with ``phi``.
    chi1 : float
        Concentration coefficient (inside pi).

    Returns
    -------
    array
        chi, dimensionless, broadcast shape.
    """
    return chi0(temperature_c) + chi1 * phi


def chi_zero(environment):
    """chi0 of every element from its environment (report eq. 8): the sum of the chi terms of
    the stimulus fields it holds: chi0(T) of the local temperature (the ``"temperature"``
    field, °C, plus the reaction's ``"heating"`` where a chemistry stimulus gives one,
    chemistry eq. 5), plus chi_SP Z of the ``"photo_chi"`` field of a light stimulus
    (:mod:`gelbots.physics.light`, light eq. 2), plus the ``"signal_chi"`` of a signal
    species (:mod:`gelbots.physics.chemistry`, chemistry eq. 6).

    Parameters
    ----------
    environment : mapping of str to array
        Named per-element fields (:func:`gelbots.stimuli.base.gel_environment`).

    Returns
    -------
    array
        chi0, dimensionless, the fields' shape.
    """
    value = chi0(local_temperature(environment))  # chemistry eq. 5
    if PHOTO_CHI in environment:
        value = value + environment[PHOTO_CHI]  # light eq. 2
    if SIGNAL_CHI in environment:
        value = value + environment[SIGNAL_CHI]  # chemistry eq. 6
    return value


def osmotic_pressure_chi(phi, chi_zero_value, chi1=CHI1):
    """Mixing (osmotic) pressure pi_FH = -[phi + ln(1-phi) + (chi0 + chi1 phi) phi^2] (eq. 8).

    Parameters
    ----------
    phi : array_like
        Polymer volume fraction, in (0, 1).
    chi_zero_value : array_like
        chi0 (dimensionless), broadcastable with ``phi``.
    chi1 : float
        Concentration coefficient of chi.

    Returns
    -------
    array
        pi_FH in kT/v0, broadcast shape. Positive (swelling) in good solvent.
    """
    xp = array_namespace(phi, chi_zero_value)
    phi = xp.asarray(phi, dtype=float)
    return -(phi + xp.log1p(-phi) + (chi_zero_value + chi1 * phi) * phi**2)


def osmotic_pressure_derivative_chi(phi, chi_zero_value, chi1=CHI1):
    """d pi_FH / d phi = phi/(1-phi) - 2 chi0 phi - 3 chi1 phi^2.

    Parameters
    ----------
    phi : array_like
        Polymer volume fraction, in (0, 1).
    chi_zero_value : array_like
        chi0 (dimensionless), broadcastable with ``phi``.
    chi1 : float
        Concentration coefficient of chi.

    Returns
    -------
    array
        d pi_FH / d phi in kT/v0, broadcast shape.
    """
    xp = array_namespace(phi, chi_zero_value)
    phi = xp.asarray(phi, dtype=float)
    return phi / (1.0 - phi) - 2.0 * chi_zero_value * phi - 3.0 * chi1 * phi**2


def mixing_free_energy_chi(phi, chi_zero_value, chi1=CHI1):
    """Mixing free energy per unit *current* volume (docs/model.md eq. 2.3).

    f_FH = (1-phi) ln(1-phi) + chi0 phi (1-phi) - (chi1/2) phi^3, which gives back
    pi_FH = phi df/dphi - f exactly (terms linear in phi are dropped: they do not change pi).

    Parameters
    ----------
    phi : array_like
        Polymer volume fraction, in (0, 1).
    chi_zero_value : array_like
        chi0 (dimensionless), broadcastable with ``phi``.
    chi1 : float
        Concentration coefficient of chi.

    Returns
    -------
    array
        f_FH in kT/v0, broadcast shape.
    """
    xp = array_namespace(phi, chi_zero_value)
    phi = xp.asarray(phi, dtype=float)
    return (1.0 - phi) * xp.log1p(-phi) + chi_zero_value * phi * (1.0 - phi) - 0.5 * chi1 * phi**3


def osmotic_pressure(phi, temperature_c, chi1=CHI1):
    """:func:`osmotic_pressure_chi` at chi0(T), T in °C (kT/v0)."""
    return osmotic_pressure_chi(phi, chi0(temperature_c), chi1)


def osmotic_pressure_derivative(phi, temperature_c, chi1=CHI1):
    """:func:`osmotic_pressure_derivative_chi` at chi0(T), T in °C (kT/v0)."""
    return osmotic_pressure_derivative_chi(phi, chi0(temperature_c), chi1)


def mixing_free_energy(phi, temperature_c, chi1=CHI1):
    """:func:`mixing_free_energy_chi` at chi0(T), T in °C (kT/v0)."""
    return mixing_free_energy_chi(phi, chi0(temperature_c), chi1)
