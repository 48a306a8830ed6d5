"""Interpolation tables for the chain functions of the explicit step (docs/model.md §6.9, §7).

The strand stiffness and the steady unfolded fraction need, per element and step, the inverse
Langevin function of up to three extensions (docs/model.md §6.9); evaluated directly (Newton
iterations, :mod:`gelbots.physics.langevin`) they dominate the step. Both are smooth functions
of one variable, so they are tabulated once and interpolated by piecewise cubic Hermite
polynomials on a uniform grid:

* h(x) = (1 - x) zeta(x) on x in [0, 1] (universal; smooth, h(0) = 1, h(1) = 1/3 since
  L^-1(y) = 1/(1 - y) up to exponentially small terms), and zeta(x) = h(x) / (1 - x);
* p_U(x_n) on x_n = lam_bar / sqrt(n) in [0, 1] for each loop material (report eq. 6,
  docs/model.md eq. 6.1; p_U(1) = 1 with zero slope, as 1 - p_U vanishes like exp(-gamma/(1 - x))).

Values and slopes at the nodes come from the direct evaluation (slopes by forward-mode
differentiation), evaluated eagerly once and cached per material. With
:data:`INTERVALS` intervals the interpolation error is below 1e-12 relative for zeta and
1e-11 absolute for p_U (checked against the direct evaluation in ``tests/test_tables.py``).
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from gelbots.physics.chains import unfolded_fraction_steady
from gelbots.physics.langevin import zeta

INTERVALS = 8192


def _hermite_coefficients(values, slopes, step):
    """Per-interval cubic coefficients c0..c3 (in t in [0, 1]) from node values and slopes."""
    y0, y1 = values[:-1], values[1:]
    d0, d1 = slopes[:-1] * step, slopes[1:] * step
    return np.stack([y0, d0, 3.0 * (y1 - y0) - 2.0 * d0 - d1, 2.0 * (y0 - y1) + d0 + d1])


def _with_slopes(values_and_slopes):
    """Eager (also under jit) values and slopes at the grid points, closed at x = 1."""
    grid = np.linspace(0.0, 1.0, INTERVALS + 1)[:-1]
    # at the smallest normal float the derivative of |x| in the chain functions is 1, not the
    # subgradient 0 of x = 0 (the values agree)
    points = np.maximum(grid, np.finfo(float).tiny)
    with jax.ensure_compile_time_eval():
        values, slopes = values_and_slopes(jnp.asarray(points))
    return np.asarray(values), np.asarray(slopes)


@jax.jit
def _h_and_slope(x):
    return jax.jvp(lambda y: (1.0 - y) * zeta(y), (x,), (jnp.ones_like(x),))


@functools.partial(jax.jit, static_argnames=("density_model", "closure_model", "segments"))
def _steady_and_slope(x, n, l, gamma_over_b, kappa, density_model, closure_model, segments):
    if segments is not None:
        n, l = segments

    def steady(y):
        lam = y * jnp.sqrt(jnp.asarray(n, dtype=float))
        return unfolded_fraction_steady(
            lam, n, l, gamma_over_b, kappa, density_model, closure_model
        )

    return jax.jvp(steady, (x,), (jnp.ones_like(x),))


@functools.lru_cache(maxsize=1)
def zeta_table() -> np.ndarray:
    """Cubic coefficients of h(x) = (1 - x) zeta(x) on [0, 1], shape (4, INTERVALS)."""
    values, slopes = _with_slopes(_h_and_slope)
    values, slopes = np.append(values, 1.0 / 3.0), np.append(slopes, -1.0 / 3.0)
    return _hermite_coefficients(values, slopes, 1.0 / INTERVALS)


@functools.lru_cache(maxsize=64)
def unfolded_fraction_table(
    n: float, l: float, gamma_over_b: float, kappa: float, density_model: str, closure_model: str
) -> np.ndarray:
    """Cubic coefficients of the steady p_U(x_n), x_n = lam_bar / sqrt(n) in [0, 1].

    Parameters
    ----------
    n, l, gamma_over_b, kappa : float
        Loop material (docs/model.md §6.1-6.6).
    density_model, closure_model : str
        Chain statistics.

    Returns
    -------
    array, shape (4, INTERVALS)
    """
    exact = "exact" in (density_model, closure_model)
    segments = (int(n), int(l)) if exact else None

    def values_and_slopes(x):
        return _steady_and_slope(
            x, n, l, gamma_over_b, kappa, density_model, closure_model, segments
        )

    values, slopes = _with_slopes(values_and_slopes)
    values, slopes = np.append(values, 1.0), np.append(slopes, 0.0)
    return _hermite_coefficients(values, slopes, 1.0 / INTERVALS)


def interpolate(coefficients, x, row=None):
    """Piecewise cubic at x in [0, 1] (clamped) from tables of :data:`INTERVALS` intervals.

    Parameters
    ----------
    coefficients : array, shape (4, INTERVALS) or (4, R * INTERVALS)
        Cubic coefficients per interval; R tables side by side.
    x : array
        Arguments.
    row : int array or None
        Table of every element (R tables), broadcastable with ``x``.

    Returns
    -------
    array, shape of ``x``
    """
    u = jnp.clip(x, 0.0, 1.0) * INTERVALS
    i = jnp.minimum(jnp.floor(u), INTERVALS - 1.0)
    t = u - i
    index = i.astype(jnp.int32)
    if row is not None:
        index = index + row * INTERVALS
    c0, c1, c2, c3 = (jnp.take(jnp.asarray(c), index, mode="clip") for c in coefficients)
    return c0 + t * (c1 + t * (c2 + t * c3))


def table_zeta(x):
    """zeta(x) = L^-1(x) / (3x) for 0 <= x < 1 by interpolation (see module doc).

    Parameters
    ----------
    x : array
        Relative extension, 0 <= x < 1.

    Returns
    -------
    array
        zeta(x), same shape, to about 1e-12 relative.
    """
    return interpolate(zeta_table(), x) / (1.0 - x)
