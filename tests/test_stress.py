"""Elastic stress with finite extensibility and loops (report eqs. 7-11, docs/model.md §2.3, §6.8-6.9)."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import gelbots  # noqa: F401  (float64 for JAX)
from gelbots.physics.flory_huggins import osmotic_pressure
from gelbots.physics.langevin import inverse_langevin
from gelbots.physics.material import GelMaterial
from gelbots.physics.stress import (
    effective_zeta,
    elastic_isotropic_stress,
    energy_density,
    free_swelling_residual,
    principal_stress,
    steady_unfolded_fraction,
    strand_extension_limit,
)

RNG = np.random.default_rng(7)
STRETCHES = RNG.uniform(0.8, 1.6, size=(20, 3))
LOOPS = GelMaterial(phi0=0.3, c0=5e-4, n=4, l=4)


def zeta_ref(x):
    """zeta(x) = L^-1(x)/(3x) written out here (independent of the package's zeta)."""
    x = np.asarray(x, dtype=float)
    return inverse_langevin(x) / (3.0 * x)


def eq9(lam, material, t):
    """Report eq. 9 (neo-Hookean) + eq. 7, written out."""
    phi = material.phi0 / np.prod(lam, axis=-1)
    r = phi / material.phi0
    p = material.c0 * r / 2 + osmotic_pressure(phi, t)
    return material.c0 * r[..., None] * lam**2 - p[..., None]


def eq10(lam, material, t, n):
    """Report eq. 10 (FJC strands of n segments) + eq. 7, written out."""
    phi = material.phi0 / np.prod(lam, axis=-1)
    r = phi / material.phi0
    lam_bar = np.sqrt(np.sum(lam**2, axis=-1) / 3)
    z, z0 = zeta_ref(lam_bar / np.sqrt(n)), zeta_ref(1 / np.sqrt(n))
    p = material.c0 * z0 * r / 2 + osmotic_pressure(phi, t)
    return (material.c0 * r * z)[..., None] * lam**2 - p[..., None]


def test_infinite_n_is_exactly_neo_hookean():
    m = GelMaterial(n=math.inf)
    got = principal_stress(STRETCHES, m, 20.0)
    np.testing.assert_allclose(got, eq9(STRETCHES, m, 20.0), rtol=1e-14, atol=0)
    z, z0 = effective_zeta(STRETCHES[:, 0], m)
    assert np.all(z == 1.0) and np.all(z0 == 1.0)


def test_fjc_matches_eq10_and_tends_to_eq9():
    m = GelMaterial(n=4)
    np.testing.assert_allclose(
        principal_stress(STRETCHES, m, 15.0), eq10(STRETCHES, m, 15.0, 4), rtol=1e-13
    )
    # zeta -> 1 as x -> 0: eq. 10 -> eq. 9 as n -> inf, with the 3x^2/5 correction
    big = GelMaterial(n=1e8)
    diff = principal_stress(STRETCHES, big, 15.0) - eq9(STRETCHES, big, 15.0)
    assert np.max(np.abs(diff)) < 1e-3 * 1e-8 * 10


def test_loops_with_l_zero_is_eq10():
    m = GelMaterial(phi0=0.3, c0=5e-4, n=4, l=0)
    np.testing.assert_allclose(
        principal_stress(STRETCHES, m, 15.0), eq10(STRETCHES, m, 15.0, 4), rtol=1e-13
    )


@pytest.mark.parametrize("model", ["shared-end-to-end", "report-literal"])
def test_forced_p_u_zero_is_folded_strand(model):
    m = LOOPS.with_(strand_model=model)
    got = principal_stress(STRETCHES, m, 15.0, p_u=0.0)
    np.testing.assert_allclose(got, eq10(STRETCHES, m, 15.0, 4), rtol=1e-13)


def test_forced_p_u_one_report_literal_is_n_plus_l_strand():
    m = LOOPS.with_(strand_model="report-literal")
    got = principal_stress(STRETCHES, m, 15.0, p_u=1.0)
    np.testing.assert_allclose(got, eq10(STRETCHES, m, 15.0, 8), rtol=1e-13)


def test_forced_p_u_one_shared_end_to_end_written_out():
    # docs/model.md §6.8 (B): c0 (phi/phi0) n/(n+l) zeta(lam_bar sqrt(n)/(n+l)) B - c0 phi zeta(n^-1/2)/(2 phi0) I
    m, n, l = LOOPS, 4.0, 4.0
    lam = STRETCHES
    phi = m.phi0 / np.prod(lam, axis=-1)
    r = phi / m.phi0
    lam_bar = np.sqrt(np.sum(lam**2, axis=-1) / 3)
    z = n / (n + l) * zeta_ref(lam_bar * np.sqrt(n) / (n + l))
    p = m.c0 * zeta_ref(1 / np.sqrt(n)) * r / 2 + osmotic_pressure(phi, 15.0)
    want = (m.c0 * r * z)[:, None] * lam**2 - p[:, None]
    np.testing.assert_allclose(principal_stress(lam, m, 15.0, p_u=1.0), want, rtol=1e-13)


@pytest.mark.parametrize("model", ["shared-end-to-end", "report-literal"])
def test_mixture_is_linear_in_p_u(model):
    # report eq. 11: sigma = p_U sigma_el(n+l) + (1 - p_U) sigma_el(n) - pi
    m = LOOPS.with_(strand_model=model)
    s0 = principal_stress(STRETCHES, m, 20.0, p_u=0.0)
    s1 = principal_stress(STRETCHES, m, 20.0, p_u=1.0)
    p = RNG.uniform(0, 1, size=STRETCHES.shape[0])
    got = principal_stress(STRETCHES, m, 20.0, p_u=p)
    np.testing.assert_allclose(got, p[:, None] * s1 + (1 - p[:, None]) * s0, rtol=1e-12, atol=1e-18)


def test_loop_fraction_and_plain_strands():
    # docs/model.md §6.1: f_L [p_U sigma(n+l) + (1-p_U) sigma(n)] + (1 - f_L) sigma(n_plain)
    f_l, n_plain, p = 0.3, 7.0, 0.4
    m = LOOPS.with_(strand_model="report-literal", loop_fraction=f_l, n_plain=n_plain)
    lam = STRETCHES
    pi = osmotic_pressure(m.phi0 / np.prod(lam, axis=-1), 15.0)[:, None]
    want = (
        f_l * (p * eq10(lam, m, 15.0, 8) + (1 - p) * eq10(lam, m, 15.0, 4))
        + (1 - f_l) * eq10(lam, m, 15.0, n_plain)
        + 0 * pi
    )
    np.testing.assert_allclose(principal_stress(lam, m, 15.0, p_u=p), want, rtol=1e-12)
    # no loops at all (f_L = 0): plain strands of n + l segments
    plain = LOOPS.with_(loop_fraction=0.0)
    np.testing.assert_allclose(
        principal_stress(lam, plain, 15.0), eq10(lam, plain, 15.0, 8), rtol=1e-13
    )


def test_steady_state_uses_chains_and_is_finite_up_to_the_limit():
    lam = np.linspace((0.3 / 0.99) ** (1 / 3), strand_extension_limit(LOOPS) * (1 - 1e-9), 3000)
    p = steady_unfolded_fraction(lam, LOOPS)
    assert np.all((p >= 0) & (p <= 1)) and np.all(np.diff(p) >= -1e-15)
    assert np.all(p[lam >= 2.0] == 1.0)  # a folded strand cannot exceed R = n b
    sigma = free_swelling_residual(lam, LOOPS, 15.0)
    assert np.all(np.isfinite(sigma))
    np.testing.assert_allclose(
        free_swelling_residual(lam, LOOPS, 15.0),
        free_swelling_residual(lam, LOOPS, 15.0, p_u=p),
        rtol=1e-14,
    )


def test_limits_and_infinities():
    assert strand_extension_limit(GelMaterial(n=math.inf)) == math.inf
    assert strand_extension_limit(GelMaterial(n=4)) == pytest.approx(2.0)
    assert strand_extension_limit(LOOPS) == pytest.approx(4.0)  # (n+l)/sqrt(n)
    assert strand_extension_limit(LOOPS.with_(strand_model="report-literal")) == pytest.approx(
        math.sqrt(8)
    )
    assert strand_extension_limit(LOOPS.with_(loop_fraction=0.5, n_plain=5)) == pytest.approx(
        math.sqrt(5)
    )
    # a folded strand forced to stay folded beyond full extension: infinite tension, not NaN
    z, _ = effective_zeta(np.array([2.5]), LOOPS, p_u=0.5)
    assert z[0] == np.inf
    z, _ = effective_zeta(np.array([2.5]), LOOPS, p_u=1.0)
    assert np.isfinite(z[0])


def test_isotropic_helpers_agree_with_principal_stress():
    lam = np.linspace(0.8, 2.5, 7)
    full = principal_stress(np.stack([lam] * 3, axis=-1), LOOPS, 25.0)
    np.testing.assert_allclose(free_swelling_residual(lam, LOOPS, 25.0), full[:, 0], rtol=1e-13)
    pi = osmotic_pressure(LOOPS.phi0 / lam**3, 25.0)
    np.testing.assert_allclose(elastic_isotropic_stress(lam, LOOPS) - pi, full[:, 1], rtol=1e-13)


def _stress_from_energy(material, lam, t, p_u=None):
    """sigma_i = (lam_i / J) dW/dlam_i by central differences."""
    out = np.empty(3)
    j = np.prod(lam)
    for i in range(3):
        h = 1e-6 * lam[i]
        up, dn = lam.copy(), lam.copy()
        up[i] += h
        dn[i] -= h
        dw = (energy_density(up, material, t, p_u) - energy_density(dn, material, t, p_u)) / (2 * h)
        out[i] = lam[i] / j * dw
    return out


@pytest.mark.parametrize(
    ("material", "p_u"),
    [
        (GelMaterial(n=math.inf), None),
        (GelMaterial(n=4), None),
        (LOOPS, 0.3),
        (LOOPS.with_(strand_model="report-literal"), 0.7),
        (LOOPS.with_(loop_fraction=0.6, n_plain=6.0), 0.5),
    ],
)
def test_stress_is_energy_gradient_for_frozen_p_u(material, p_u):
    # docs/model.md eq. 2.2 and §6.9: sigma_i = (lam_i/J) dW/dlam_i at fixed p_U
    for lam in STRETCHES[:5]:
        got = principal_stress(lam, material, 18.0, p_u)
        want = _stress_from_energy(material, lam.copy(), 18.0, p_u)
        np.testing.assert_allclose(got, want, rtol=1e-6, atol=1e-11)


def test_energy_requires_p_u_with_loops():
    with pytest.raises(ValueError, match="p_u"):
        energy_density(STRETCHES, LOOPS, 15.0)


@pytest.mark.slow
def test_jax_in_jax_out_jit_and_derivative():
    # one jitted function (one compilation keeps the test fast)
    m, fjc = LOOPS, GelMaterial(n=4)

    @jax.jit
    def run(s, lam):
        stress = principal_stress(s, m, 15.0)
        ze, z0 = effective_zeta(s[:, 0], m)
        dw = jax.grad(lambda v: energy_density(v, fjc, 15.0))(lam)
        return stress, ze, z0, lam * dw / jnp.prod(lam)

    lam = np.array([1.1, 1.2, 1.3])
    stress, ze, z0, from_energy = run(jnp.asarray(STRETCHES[:4]), jnp.asarray(lam))
    assert isinstance(stress, jax.Array) and stress.dtype == jnp.float64
    np.testing.assert_allclose(
        np.asarray(stress), principal_stress(STRETCHES[:4], m, 15.0), rtol=1e-12
    )
    want_ze, want_z0 = effective_zeta(STRETCHES[:4, 0], m)
    np.testing.assert_allclose(np.asarray(ze), want_ze, rtol=1e-12)
    np.testing.assert_allclose(np.asarray(z0), want_z0, rtol=1e-12)
    np.testing.assert_allclose(
        np.asarray(from_energy), principal_stress(lam, fjc, 15.0), rtol=1e-10
    )


def test_shape_checks():
    with pytest.raises(ValueError, match="shape"):
        principal_stress(np.ones(2), LOOPS, 15.0)
