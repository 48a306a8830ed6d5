"""Photo-responsive spirobenzopyran (SP) pNIPAAm gels: chromophore kinetics, the chi coupling
and Beer-Lambert attenuation (Kuksenok & Balazs, Adv. Funct. Mater. 23, 4601 (2013)).

SP chromophores bound to the network are hydrophilic in the dark and turn hydrophobic under
blue light, so a lit gel shrinks. Per element, Z in [0, 1] is the fraction of chromophores in
the hydrophobic (closed-ring) form:

    dZ/dt = k_L I (1 - Z) - k_D Z                                       (light eq. 1)

(photo-conversion at the local intensity I against thermal relaxation in the dark), and the
interaction parameter gains a term linear in Z,

    chi(phi, T, Z) = chi0(T) + chi1 phi + chi_SP Z                      (light eq. 2)

At constant I, eq. 1 has the exact solution over a step dt

    Z(t + dt) = Z_ss + (Z(t) - Z_ss) exp(-(k_L I + k_D) dt),   Z_ss = k_L I / (k_L I + k_D)

(light eq. 3), which the engine uses every step: no stability limit of its own.

Light travels through the gel along one direction d and is absorbed by the chromophores
(Beer-Lambert). An element holds a fixed amount of chromophore (that of its undeformed unit
cube), so its optical depth is that amount per unit area of its cross-section seen by the
beam, A_perp:

    tau_m = alpha V0 / A_perp(m) = alpha (phi / phi0) L_par(m)          (light eq. 4)

with alpha the absorption coefficient of the undeformed gel per Delta0, V0 = 1 Delta0^3 and
L_par = V / A_perp the element's thickness along d. The intensity at an element centre is the
surface intensity times exp(-(sum of tau of the elements the beam crossed before) - tau_m / 2)
(light eq. 5): an undeformed uniform slab gives exp(-alpha depth) at every centre.

Units: time in tau0 (rates in 1/tau0), lengths in Delta0, intensity dimensionless (1 = full
illumination), alpha per Delta0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from gelbots.errors import GelbotsInputError
from gelbots.physics._xp import array_namespace

#: Environment field holding chi_SP Z of every element, read by
#: :func:`gelbots.physics.flory_huggins.chi_zero`.
PHOTO_CHI = "photo_chi"

# Defaults (docs/light.md): full light (I = 1) holds Z_ss = 0.9, which shifts chi0 by
# chi_SP Z_ss = 0.18 = 17 K of |dchi0/dT| (MODEL calibration rule chi_SP ~ dT |dchi0/dT|),
# enough to collapse a gel at room temperature; dark relaxation time 1/k_D = 10 tau0.
K_LIGHT = 0.9  # 1/tau0 at I = 1
K_DARK = 0.1  # 1/tau0
CHI_SP = 0.2
ABSORBANCE = 0.05  # per Delta0 of undeformed gel


@dataclass(frozen=True)
class PhotoParameters:
    """Constants of the SP photo-gel (validated on construction).

    Parameters
    ----------
    k_light : float
        Photo-conversion rate at unit intensity k_L, 1/tau0, > 0 (light eq. 1).
    k_dark : float
        Thermal (dark) relaxation rate k_D, 1/tau0, > 0 (light eq. 1).
    chi_sp : float
        chi_SP of light eq. 2 (> 0: the lit gel is more hydrophobic), finite.
    absorbance : float
        alpha of light eq. 4, per Delta0 of undeformed gel, >= 0 (0: no attenuation).
    """

    k_light: float = K_LIGHT
    k_dark: float = K_DARK
    chi_sp: float = CHI_SP
    absorbance: float = ABSORBANCE

    def __post_init__(self) -> None:
        checks = (
            ("k_light", self.k_light, lambda v: v > 0.0, "must be > 0 (1/tau0)"),
            ("k_dark", self.k_dark, lambda v: v > 0.0, "must be > 0 (1/tau0)"),
            ("chi_sp", self.chi_sp, lambda v: True, "must be finite"),
            ("absorbance", self.absorbance, lambda v: v >= 0.0, "must be >= 0 (per Delta0)"),
        )
        for name, value, rule, text in checks:
            ok = isinstance(value, (int, float)) and not isinstance(value, bool)
            if not (ok and math.isfinite(value) and rule(value)):
                raise GelbotsInputError(f"light.{name} = {value!r} {text}")

    def steady_fraction(self, intensity):
        """Z_ss at ``intensity`` (:func:`steady_fraction`)."""
        return steady_fraction(intensity, self.k_light, self.k_dark)

    def steady_chi_shift(self, intensity):
        """chi_SP Z_ss: the shift of chi0 under steady light of ``intensity``."""
        return self.chi_sp * self.steady_fraction(intensity)


def steady_fraction(intensity, k_light, k_dark):
    """Steady hydrophobic fraction Z_ss = k_L I / (k_L I + k_D) (light eq. 3).

    Parameters
    ----------
    intensity : array_like
        Local intensity I >= 0, any shape.
    k_light, k_dark : float or array
        Rates, 1/tau0, > 0.

    Returns
    -------
    array
        Z_ss in [0, 1), shape of ``intensity``.
    """
    xp = array_namespace(intensity)
    rate = k_light * xp.asarray(intensity, dtype=float)
    return rate / (rate + k_dark)


def advance_fraction(z, intensity, dt, k_light, k_dark):
    """Z after a step ``dt`` at constant ``intensity``: the exact solution of light eq. 1.

    Parameters
    ----------
    z : array_like
        Z at the start of the step, in [0, 1].
    intensity : array_like
        Local intensity during the step, >= 0, broadcastable with ``z``.
    dt : float or scalar array
        Step, tau0, >= 0.
    k_light, k_dark : float or array
        Rates, 1/tau0.

    Returns
    -------
    array
        Z_ss + (z - Z_ss) exp(-(k_L I + k_D) dt) (light eq. 3), broadcast shape.
    """
    xp = array_namespace(z, intensity)
    intensity = xp.asarray(intensity, dtype=float)
    z_ss = steady_fraction(intensity, k_light, k_dark)
    return z_ss + (z - z_ss) * xp.exp(-(k_light * intensity + k_dark) * dt)


def photo_chi(z, chi_sp):
    """The chromophore term of chi, chi_SP Z (light eq. 2), shape of ``z``."""
    return chi_sp * z


def projected_area(cofactors, direction):
    """Cross-section of every element seen by a beam along ``direction``, Delta0^2.

    The shadow of a parallelepiped with face area vectors a_y x a_z, a_z x a_x, a_x x a_y is
    A_perp = sum_k |d . (face area vector k)|.

    Parameters
    ----------
    cofactors : sequence of 3 arrays (3, Nx, Ny, Nz)
        The mean face area vectors (:attr:`gelbots.kinematics.ElementKinematics.cofactors`).
    direction : array (3,)
        Unit vector d.

    Returns
    -------
    array (Nx, Ny, Nz)
        A_perp (1 for an undeformed unit element).
    """
    xp = array_namespace(cofactors[0])
    return sum(
        xp.abs(direction[0] * c[0] + direction[1] * c[1] + direction[2] * c[2]) for c in cofactors
    )


def transmission(optical_depth, axis: int, from_high: bool):
    """Fraction of the surface intensity reaching every element centre (light eq. 5).

    Parameters
    ----------
    optical_depth : array (Nx, Ny, Nz)
        tau of every element (0 for elements that hold no gel).
    axis : int
        Lattice axis along which the beam crosses the columns of elements.
    from_high : bool
        The beam enters at the high-index end of ``axis`` (light from above for axis 2).

    Returns
    -------
    array (Nx, Ny, Nz)
        exp(-(tau of the elements before it) - tau / 2).
    """
    xp = array_namespace(optical_depth)
    tau = xp.flip(optical_depth, axis=axis) if from_high else optical_depth
    before = xp.cumsum(tau, axis=axis) - tau
    fraction = xp.exp(-(before + 0.5 * tau))
    return xp.flip(fraction, axis=axis) if from_high else fraction


__all__ = [
    "ABSORBANCE",
    "CHI_SP",
    "K_DARK",
    "K_LIGHT",
    "PHOTO_CHI",
    "PhotoParameters",
    "advance_fraction",
    "photo_chi",
    "projected_area",
    "steady_fraction",
    "transmission",
]
