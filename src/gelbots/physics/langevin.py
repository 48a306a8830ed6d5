"""Langevin function, its inverse and the finite-extensibility factor zeta (report eqs. 3-4, 10).

The freely jointed chain (FJC) force is F = (kT/b) L^-1(R/(N b)) (report eq. 3), with the
Langevin function L(x) = coth(x) - 1/x (report eq. 4). The finite-extensibility factor of the
8-chain stress (report eq. 10, docs/model.md eq. 2.6) is zeta(x) = L^-1(x) / (3 x), which tends to 1
for short extensions (Gaussian chains).

All functions are vectorised, work on numpy arrays (numpy out) and on JAX arrays or tracers
(JAX out, differentiable), in float64.
"""

from __future__ import annotations

import math
from fractions import Fraction

import jax
import jax.numpy as jnp
import numpy as np

from gelbots.physics._xp import array_namespace

# Below this argument L and L' use their series (the closed forms cancel badly).
_SERIES_X = 1.0
# Above this argument csch^2(x) < 1e-16 / x^2 relative: L'(x) = 1/x^2 to double precision.
_LARGE_X = 20.0
# Below this y the inverse uses its Taylor series 3y + 9y^3/5 + 297y^5/175.
_SERIES_Y = 1e-4
# Above 1 - this, L(x) = 1 - 1/x to double precision, so L^-1(y) = 1/(1 - y).
_TAIL_W = 1e-9
_NEWTON_STEPS = 3  # from the Kröger start: 5e-11 after 2 steps, 7e-16 after 3


def _bernoulli_numbers(count: int) -> list[Fraction]:
    """Exact Bernoulli numbers B_0 .. B_(count-1) (Akiyama-Tanigawa algorithm, B_1 = +1/2)."""
    row: list[Fraction] = []
    numbers = []
    for m in range(count):
        row.append(Fraction(1, m + 1))
        for j in range(m, 0, -1):
            row[j - 1] = j * (row[j - 1] - row[j])
        numbers.append(row[0])
    return numbers


def _langevin_series_coefficients(terms: int) -> np.ndarray:
    """c_k of L(x) = sum_k c_k x^(2k-1), c_k = 2^(2k) B_2k / (2k)!, k = 1..terms."""
    bernoulli = _bernoulli_numbers(2 * terms + 1)
    return np.array(
        [
            float(2 ** (2 * k) * bernoulli[2 * k] / math.factorial(2 * k))
            for k in range(1, terms + 1)
        ]
    )


# The series converges like (x/pi)^2 per term: 20 terms reach double precision for |x| < 1.
_L_COEFFS = _langevin_series_coefficients(20)
_DL_COEFFS = _L_COEFFS * (2 * np.arange(1, 21) - 1)


def _even_series(x2, coefficients):
    """sum_k coefficients[k] x2^k by Horner's rule."""
    total = 0.0 * x2 + coefficients[-1]
    for c in coefficients[-2::-1]:
        total = total * x2 + c
    return total


def langevin(x):
    """Langevin function L(x) = coth(x) - 1/x (report eq. 4).

    Uses its Bernoulli series for |x| < 1, where the closed form cancels.

    Parameters
    ----------
    x : array_like
        Dimensionless force b F / kT, any shape.

    Returns
    -------
    array
        L(x), same shape, in (-1, 1).
    """
    xp = array_namespace(x)
    x = xp.asarray(x, dtype=float)
    small = xp.abs(x) < _SERIES_X
    xs = xp.where(small, x, 0.0)
    series = xs * _even_series(xs * xs, _L_COEFFS)
    xl = xp.where(small, 1.0, x)
    closed = 1.0 / xp.tanh(xl) - 1.0 / xl
    return xp.where(small, series, closed)


def langevin_derivative(x):
    """Derivative L'(x) = 1/x^2 - csch^2(x) (Bernoulli series for |x| < 1).

    Parameters
    ----------
    x : array_like
        Dimensionless force, any shape.

    Returns
    -------
    array
        L'(x), same shape, in (0, 1/3].
    """
    xp = array_namespace(x)
    x = xp.asarray(x, dtype=float)
    ax = xp.abs(x)
    small = ax < _SERIES_X
    large = ax > _LARGE_X
    xs = xp.where(small, ax, 0.0)
    series = _even_series(xs * xs, _DL_COEFFS)
    xm = xp.where(small | large, 1.0, ax)
    middle = 1.0 / (xm * xm) - 1.0 / xp.sinh(xm) ** 2
    xb = xp.where(large, ax, 1.0)
    tail = 1.0 / (xb * xb)
    return xp.where(small, series, xp.where(large, tail, middle))


def _one_minus_langevin(x, xp):
    """1 - L(x) = 1/x - 2/expm1(2x), free of cancellation for large x (x > 0)."""
    xc = xp.minimum(x, 300.0)
    return 1.0 / x - 2.0 / xp.expm1(2.0 * xc)


def _inverse_langevin_positive(a, xp):
    """L^-1(a) for 0 <= a < 1: Kroger start, then Newton with a cancellation-free residual."""
    w = 1.0 - a
    in_range = (a >= _SERIES_Y) & (w >= _TAIL_W)
    ar = xp.where(in_range, a, 0.5)
    wr = 1.0 - ar
    a2 = ar * ar
    x = (3.0 * ar - (ar / 5.0) * (6.0 * a2 + a2 * a2 - 2.0 * a2 * a2 * a2)) / (1.0 - a2)
    upper = ar >= 0.5
    for _ in range(_NEWTON_STEPS):
        residual = xp.where(upper, wr - _one_minus_langevin(x, xp), langevin(x) - ar)
        x = x - residual / langevin_derivative(x)
    series_arg = xp.where(a < _SERIES_Y, a, 0.0)
    s2 = series_arg * series_arg
    series = series_arg * (3.0 + s2 * (9.0 / 5.0 + s2 * 297.0 / 175.0))
    tail = 1.0 / xp.where(w < _TAIL_W, w, 1.0)
    return xp.where(a < _SERIES_Y, series, xp.where(w < _TAIL_W, tail, x))


def _inverse_langevin_numpy(y):
    y = np.asarray(y, dtype=float)
    a = np.abs(y)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        x = _inverse_langevin_positive(np.where(a < 1.0, a, 0.5), np)
    x = np.where(a < 1.0, x, np.inf)
    return np.sign(y) * x


@jax.custom_jvp
def _inverse_langevin_jax(y):
    a = jnp.abs(y)
    x = _inverse_langevin_positive(jnp.where(a < 1.0, a, 0.5), jnp)
    x = jnp.where(a < 1.0, x, jnp.inf)
    return jnp.sign(y) * x


@_inverse_langevin_jax.defjvp
def _inverse_langevin_jvp(primals, tangents):
    (y,), (dy,) = primals, tangents
    x = _inverse_langevin_jax(y)
    # d L^-1 / dy = 1 / L'(L^-1(y))
    return x, dy / langevin_derivative(x)


def inverse_langevin(y):
    """Inverse Langevin function x = L^-1(y), accurate to about 1e-14 relative (docs/model.md §7).

    Padé-type start (Kröger 2015) followed by Newton steps; for y >= 0.5 the Newton residual
    uses the cancellation-free form 1 - L(x) = 1/x - 2/expm1(2x); for 1 - y < 1e-9 it returns
    1/(1 - y), which is exact to double precision there. Odd in y.

    Parameters
    ----------
    y : array_like
        Relative chain extension R/(N b), any shape, |y| < 1. |y| >= 1 returns +-inf.

    Returns
    -------
    array
        L^-1(y) (dimensionless force b F / kT), same shape. Differentiable under JAX
        (dL^-1/dy = 1/L'(L^-1(y))).
    """
    if array_namespace(y) is jnp:
        return _inverse_langevin_jax(jnp.asarray(y, dtype=float))
    return _inverse_langevin_numpy(y)


def zeta(x):
    """Finite-extensibility factor zeta(x) = L^-1(x) / (3 x) (report eq. 10, docs/model.md eq. 2.6).

    zeta(x) = 1 + 3x^2/5 + 99x^4/175 + ... for small x, so zeta -> 1 (Gaussian chain) as x -> 0,
    and zeta ~ 1/(3x(1-x)) as x -> 1.

    Parameters
    ----------
    x : array_like
        Relative chain extension lambda_bar / sqrt(N), any shape, 0 <= x < 1.

    Returns
    -------
    array
        zeta(x) >= 1, same shape.
    """
    xp = array_namespace(x)
    x = xp.asarray(x, dtype=float)
    ax = xp.abs(x)
    small = ax < _SERIES_Y
    xs = xp.where(small, ax, 0.0)
    x2 = xs * xs
    series = 1.0 + x2 * (3.0 / 5.0 + x2 * 99.0 / 175.0)
    xl = xp.where(small, 0.5, ax)
    return xp.where(small, series, inverse_langevin(xl) / (3.0 * xl))


# ---------------------------------------------------------------------------------------------
# Approximants of L^-1 from the literature, for comparison (docs/model.md §7 table). Each maps
# y in [0, 1) to an approximation of L^-1(y). Documented maximum relative errors on (0, 1)
# are in APPROXIMANT_MAX_ERRORS.


def cohen(y):
    """Cohen (1991), rounded [3/2] Padé: y (3 - y^2) / (1 - y^2)."""
    return y * (3.0 - y**2) / (1.0 - y**2)


def puso(y):
    """Puso (2003): 3y / (1 - y^3)."""
    return 3.0 * y / (1.0 - y**3)


def darabi_itskov(y):
    """Darabi & Itskov (2015): y (y^2 - 3y + 3) / (1 - y)."""
    return y * (y**2 - 3.0 * y + 3.0) / (1.0 - y)


def jedynak2015(y):
    """Jedynak (2015): y (3 - 2.6y + 0.7y^2) / ((1 - y)(1 + 0.1y))."""
    return y * (3.0 - 2.6 * y + 0.7 * y**2) / ((1.0 - y) * (1.0 + 0.1 * y))


def kroger(y):
    """Kröger (2015): [3y - (y/5)(6y^2 + y^4 - 2y^6)] / (1 - y^2)."""
    y2 = y * y
    return (3.0 * y - (y / 5.0) * (6.0 * y2 + y2**2 - 2.0 * y2**3)) / (1.0 - y2)


def petrosyan(y):
    """Petrosyan (2017): 3y + (y^2/5) sin(7y/2) + y^3/(1 - y)."""
    xp = array_namespace(y)
    return 3.0 * y + (y**2 / 5.0) * xp.sin(3.5 * y) + y**3 / (1.0 - y)


def jedynak2017(y):
    """Jedynak (2017), [9/2]-type rational approximant."""
    y2 = y * y
    num = 3.0 - 773.0 / 768.0 * y2 - 1300.0 / 1351.0 * y2**2 + 501.0 / 340.0 * y2**3
    num = num - 678.0 / 1385.0 * y2**4
    return y * num / ((1.0 - y) * (1.0 + 866.0 / 853.0 * y))


def bergstrom(y):
    """Bergström (1999), piecewise: 1.31446 tan(1.58986 y) + 0.91209 y below 0.84136, else 1/(1-y)."""
    xp = array_namespace(y)
    low = y < 0.84136
    y_low = xp.where(low, y, 0.0)
    y_high = xp.where(low, 0.0, y)
    return xp.where(low, 1.31446 * xp.tan(1.58986 * y_low) + 0.91209 * y_low, 1.0 / (1.0 - y_high))


APPROXIMANTS = {
    "cohen": cohen,
    "puso": puso,
    "darabi_itskov": darabi_itskov,
    "jedynak2015": jedynak2015,
    "kroger": kroger,
    "petrosyan": petrosyan,
    "jedynak2017": jedynak2017,
    "bergstrom": bergstrom,
}

# Maximum relative error on (0, 1) against an exact reference (docs/model.md §7, recomputed there).
APPROXIMANT_MAX_ERRORS = {
    "cohen": 0.0494,
    "puso": 0.046,
    "darabi_itskov": 0.0264,
    "jedynak2015": 0.0151,
    "kroger": 0.00275,
    "petrosyan": 0.0018,
    "jedynak2017": 0.00077,
    "bergstrom": 0.00063,
}


def log_sinh_over_x(beta):
    """ln(sinh(beta)/beta), overflow-free for any beta (even in beta).

    Uses beta^2/6 - beta^4/180 for |beta| < 1e-3 and
    |beta| + ln(1 - exp(-2|beta|)) - ln 2 - ln|beta| otherwise (docs/model.md §6.4).

    Parameters
    ----------
    beta : array_like
        Dimensionless force, any shape.

    Returns
    -------
    array
        ln(sinh(beta)/beta), same shape.
    """
    xp = array_namespace(beta)
    b = xp.abs(xp.asarray(beta, dtype=float))
    small = b < 1e-3
    bs = xp.where(small, b, 0.0)
    series = bs * bs * (1.0 / 6.0 - bs * bs / 180.0)
    bl = xp.where(small, 1.0, b)
    closed = bl + xp.log1p(-xp.exp(-2.0 * bl)) - np.log(2.0) - xp.log(bl)
    return xp.where(small, series, closed)


def fjc_strand_free_energy(x, segments):
    """Free energy of one FJC strand held at relative extension x (units kT).

    w(x) = N [x beta - ln(sinh(beta)/beta)], beta = L^-1(x): the Legendre transform of the
    FJC's log partition function. Its derivative is dw/dx = N beta, so for the 8-chain strand
    stretched by lambda_bar (x = lambda_bar sqrt(n)/N) it gives the stress factor zeta of
    report eq. 10. Zero at x = 0; 3 N x^2 / 2 for small x (Gaussian).

    Parameters
    ----------
    x : array_like
        Relative extension R/(N b), any shape, 0 <= x < 1.
    segments : array_like
        Number of Kuhn segments N, broadcastable with ``x``.

    Returns
    -------
    array
        w in kT, broadcast shape.
    """
    beta = inverse_langevin(x)
    return segments * (x * beta - log_sinh_over_x(beta))
