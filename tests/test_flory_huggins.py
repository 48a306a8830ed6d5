"""Flory-Huggins chi(T) for pNIPAAm and the osmotic pressure (docs/model.md §2.3, §3)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import gelbots  # noqa: F401
from gelbots.physics import flory_huggins as fh


@pytest.mark.parametrize(
    ("temperature", "expected", "digits"),
    [(15, 0.284, 3), (20, 0.3375, 4), (25, 0.389, 3), (30, 0.439, 3), (35, 0.487, 3)],
)
def test_chi0_table(temperature, expected, digits):
    assert round(float(fh.chi0(temperature)), digits) == pytest.approx(expected, abs=1e-12)


def test_chi0_closed_form():
    # chi0(T) = 3.4165 - 902.6 K / T (docs/model.md §3)
    t = np.array([5.0, 33.0, 40.0])
    np.testing.assert_allclose(fh.chi0(t), 3.4165 - 902.6 / (t + 273.15), atol=2e-4)


@pytest.mark.slow
def test_osmotic_pressure_is_phi_df_minus_f():
    phi = jnp.linspace(0.01, 0.9, 50)
    t = 22.0
    f = lambda p: fh.mixing_free_energy(p, t)  # noqa: E731
    df = jax.vmap(jax.grad(f))(phi)
    np.testing.assert_allclose(
        np.asarray(phi * df - f(phi)), np.asarray(fh.osmotic_pressure(phi, t)), rtol=1e-12
    )


def test_osmotic_pressure_derivative_matches_autodiff():
    phi = jnp.linspace(0.01, 0.9, 50)
    grad = jax.vmap(jax.grad(lambda p: fh.osmotic_pressure(p, 31.0)))(phi)
    np.testing.assert_allclose(
        np.asarray(grad), np.asarray(fh.osmotic_pressure_derivative(phi, 31.0)), rtol=1e-12
    )


def test_dilute_limit_is_van_t_hoff_like():
    # pi = -(phi + ln(1-phi) + chi phi^2) -> (1/2 - chi0) phi^2 for small phi
    phi = 1e-4
    expected = (0.5 - fh.chi0(20.0)) * phi**2
    assert float(fh.osmotic_pressure(np.array(phi), 20.0)) == pytest.approx(
        float(expected), rel=1e-3
    )
