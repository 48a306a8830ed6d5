"""Langevin function, its inverse and zeta against an mpmath reference (docs/model.md §7)."""

import jax
import jax.numpy as jnp
import mpmath as mp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import gelbots  # noqa: F401  (float64)
from gelbots.physics import langevin as lv

mp.mp.dps = 40


def _reference_inverse(y: float) -> mp.mpf:
    """L^-1(y) to 40 digits: bracketed root of coth(x) - 1/x - y in mpmath."""
    y = mp.mpf(y)
    if y < mp.mpf("1e-3"):
        guess = 3 * y
    else:
        guess = 1 / (1 - y) if y > 0.9 else 3 * y / (1 - y * y)
    return mp.findroot(lambda x: mp.coth(x) - 1 / x - y, guess, tol=mp.mpf(10) ** -35)


def _grid():
    """Arguments on (1e-5, 1 - 1e-12), dense near both ends."""
    return np.unique(
        np.concatenate(
            [
                np.logspace(-5, -0.3, 60),
                1.0 - np.logspace(-12, -0.3, 60),
                np.linspace(0.05, 0.95, 19),
            ]
        )
    )


def test_inverse_langevin_matches_high_precision_reference():
    ys = _grid()
    xs = lv.inverse_langevin(ys)
    errors = [abs((x - _reference_inverse(y)) / _reference_inverse(y)) for x, y in zip(xs, ys)]
    assert float(max(errors)) <= 1e-12


def test_inverse_langevin_numpy_and_jax_agree_and_is_odd():
    ys = np.array([-0.999, -0.4, 0.0, 1e-6, 0.3, 0.7, 1 - 1e-10])
    x_np = lv.inverse_langevin(ys)
    x_jax = np.asarray(jax.jit(lv.inverse_langevin)(jnp.asarray(ys)))
    np.testing.assert_allclose(x_np, x_jax, rtol=1e-15, atol=0)
    np.testing.assert_allclose(lv.inverse_langevin(-ys), -x_np, rtol=0, atol=0)
    assert x_np[2] == 0.0


@settings(max_examples=200, deadline=None)
@given(st.floats(min_value=1e-8, max_value=1 - 1e-9))
def test_langevin_of_inverse_is_identity(y):
    x = lv.inverse_langevin(np.array(y))
    assert abs(float(lv.langevin(x)) - y) <= 4e-15 * y


def test_langevin_series_and_closed_form_meet():
    for x in (0.05, 0.5, 0.9999999, 1.0, 1.0000001, 3.0, 25.0):
        exact = mp.coth(mp.mpf(x)) - 1 / mp.mpf(x)
        assert abs(float(lv.langevin(np.array(x))) - float(exact)) <= 4e-15 * float(exact)
        d_exact = 1 / mp.mpf(x) ** 2 - mp.csch(mp.mpf(x)) ** 2
        assert abs(float(lv.langevin_derivative(np.array(x))) - float(d_exact)) <= 1e-12 * float(
            d_exact
        )


@pytest.mark.slow
def test_inverse_langevin_derivative_by_autodiff():
    ys = jnp.array([1e-6, 0.2, 0.6, 0.95, 0.9999])
    grad = jax.vmap(jax.grad(lv.inverse_langevin))(ys)
    expected = 1.0 / lv.langevin_derivative(lv.inverse_langevin(np.asarray(ys)))
    np.testing.assert_allclose(np.asarray(grad), expected, rtol=1e-12)


def test_zeta_limits_and_values():
    assert float(lv.zeta(np.array(0.0))) == 1.0
    small = 1e-3
    assert abs(float(lv.zeta(np.array(small))) - (1 + 0.6 * small**2)) < 1e-11
    for x in (0.2, 0.5, 0.9):
        assert abs(float(lv.zeta(np.array(x))) - float(_reference_inverse(x) / (3 * x))) < 1e-13
    # zeta ~ 1/(3x(1-x)) as x -> 1
    x = 1 - 1e-6
    assert float(lv.zeta(np.array(x))) * 3 * x * (1 - x) == pytest.approx(1.0, rel=1e-5)


@pytest.mark.slow
def test_fjc_strand_free_energy_derivative_is_n_beta():
    xs = jnp.array([1e-5, 0.1, 0.5, 0.9, 0.99])
    grad = jax.vmap(jax.grad(lambda x: lv.fjc_strand_free_energy(x, 4.0)))(xs)
    np.testing.assert_allclose(
        np.asarray(grad), 4.0 * lv.inverse_langevin(np.asarray(xs)), rtol=1e-10
    )
    # Gaussian limit: w = 3 N x^2 / 2
    assert float(lv.fjc_strand_free_energy(np.array(1e-3), 4.0)) == pytest.approx(6e-6, rel=1e-5)


def test_log_sinh_over_x_no_overflow():
    betas = np.array([0.0, 1e-4, 0.5, 10.0, 800.0])
    values = lv.log_sinh_over_x(betas)
    assert np.all(np.isfinite(values))
    for b, v in zip(betas[1:4], values[1:4]):
        assert v == pytest.approx(float(mp.log(mp.sinh(b) / b)), rel=1e-12)
    assert values[4] == pytest.approx(800 - np.log(2) - np.log(800), rel=1e-15)


@pytest.mark.parametrize("name", sorted(lv.APPROXIMANT_MAX_ERRORS))
def test_approximant_maximum_errors(name):
    """Each literature approximant's max relative error on (0,1) is the docs/model.md §7 figure."""
    ys = np.linspace(1e-4, 1 - 1e-6, 20001)
    exact = lv.inverse_langevin(ys)
    error = np.max(np.abs(lv.APPROXIMANTS[name](ys) / exact - 1.0))
    documented = lv.APPROXIMANT_MAX_ERRORS[name]
    assert error == pytest.approx(documented, rel=0.05)
