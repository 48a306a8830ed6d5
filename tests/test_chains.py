"""Tests of gelbots.physics.chains against docs/model.md §6 numbers and independent formulas."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import mpmath as mp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import quad, solve_ivp

import gelbots  # noqa: F401  (float64 JAX)
from gelbots.errors import GelbotsInputError
from gelbots.physics.chains import (
    contact_probability,
    end_to_end_density,
    fjc_force,
    log_end_to_end_density,
    loop_closure_density,
    refolding_rate,
    rupture_rate,
    unfolded_fraction_steady,
    unfolded_fraction_update,
)

MODELS = [(d, c) for d in ("saddle", "exact") for c in ("gaussian", "exact")]


# ---------------------------------------------------------------------------------------------
# Independent reference formulas (mpmath, written straight from the equations)


def _mp_inverse_langevin(x):
    return mp.findroot(
        lambda b: mp.coth(b) - 1 / b - x, 3 * x / (1 - x**2) if x < 0.9 else 1 / (1 - x)
    )


def _mp_saddle_log_density(R, N):
    """ln of docs/model.md eq. (6.2), literally, at 40 digits."""
    with mp.workdps(40):
        R, N = mp.mpf(R), mp.mpf(N)
        x = R / N
        beta = _mp_inverse_langevin(x)
        pref = beta**2 / ((2 * mp.pi * N) ** 1.5 * x * mp.sqrt(1 - (beta / mp.sinh(beta)) ** 2))
        return float(mp.log(pref) + N * mp.log(mp.sinh(beta) / beta) - N * x * beta)


def _mp_treloar_density(R, N):
    """docs/model.md eq. (6.3), literally, at 40 digits (b = 1)."""
    with mp.workdps(40):
        R = mp.mpf(R)
        total = mp.mpf(0)
        k = 0
        while k <= (N - R) / 2:
            total += (-1) ** k * mp.binomial(N, k) * (N - 2 * k - R) ** (N - 2)
            k += 1
        return float(total / (2 ** (N + 1) * mp.pi * mp.factorial(N - 2) * R))


def _gaussian_density(R, N):
    return (3 / (2 * np.pi * N)) ** 1.5 * np.exp(-3 * R**2 / (2 * N))


def _gaussian_contact(R, n, l):
    """docs/model.md §6.6 closed form (Gaussian densities and Gaussian closure)."""
    return (
        (3 / (2 * np.pi)) ** 1.5
        * ((n + l) / (n * l)) ** 1.5
        * np.exp(-1.5 * R**2 * (1 / n - 1 / (n + l)))
    )


# ---------------------------------------------------------------------------------------------
# FJC force


def test_fjc_force_inverts_langevin():
    R = np.linspace(0.1, 3.9, 9)
    f = fjc_force(R, 4)
    np.testing.assert_allclose(1 / np.tanh(f) - 1 / f, R / 4, rtol=1e-12)
    np.testing.assert_allclose(fjc_force(2 * R, 4, b=2.0), f, rtol=1e-13)
    assert np.isinf(fjc_force(4.0, 4))


# ---------------------------------------------------------------------------------------------
# End-to-end densities (docs/model.md §6.4)


def test_saddle_density_gaussian_limit():
    for N in (4, 10, 100):
        R = N * np.array([1e-9, 1e-6, 1e-4, 1e-3])
        np.testing.assert_allclose(end_to_end_density(R, N), _gaussian_density(R, N), rtol=5e-6)
    # x = 0 exactly: the prefactor limit 3^(3/2)
    np.testing.assert_allclose(end_to_end_density(0.0, 4), (3 / (8 * np.pi)) ** 1.5, rtol=1e-14)


@pytest.mark.parametrize("N", [4, 20, 100])
@pytest.mark.parametrize("x", [0.002, 0.1, 0.5, 0.9, 0.999, 0.99999])
def test_saddle_density_matches_literal_formula(N, x):
    got = log_end_to_end_density(N * x, N)
    want = _mp_saddle_log_density(N * x, N)
    assert got == pytest.approx(want, rel=1e-10, abs=1e-10)


def test_saddle_density_no_overflow_near_full_extension():
    x = 1 - np.logspace(-1, -12, 45)
    for N in (3, 4, 8, 20, 50, 100):
        log_p = log_end_to_end_density(N * x, N)
        assert np.all(np.isfinite(log_p))
        assert np.all(np.diff(log_p) < 0)  # decreasing towards full extension
        assert np.all(end_to_end_density(N * x, N) >= 0)
    assert log_end_to_end_density(4.0, 4) == -np.inf


@pytest.mark.parametrize("N,norm", [(4, 1.283), (8, 1.113), (20, 1.040), (50, 1.015)])
def test_saddle_normalisation(N, norm):
    value, _ = quad(lambda R: 4 * np.pi * R**2 * end_to_end_density(R, N), 0, N, limit=200)
    assert value == pytest.approx(norm, abs=6e-4)


def test_saddle_second_moment_n4():
    norm, _ = quad(lambda R: 4 * np.pi * R**2 * end_to_end_density(R, 4), 0, 4, limit=200)
    m2, _ = quad(lambda R: 4 * np.pi * R**4 * end_to_end_density(R, 4), 0, 4, limit=200)
    assert m2 / norm / 4 == pytest.approx(1.028, abs=6e-4)


@pytest.mark.parametrize("N", [3, 4, 6, 8])
def test_exact_density_normalised(N):
    points = list(range(1, N))
    density = lambda R: end_to_end_density(R, N, model="exact")  # noqa: E731
    norm, _ = quad(lambda R: 4 * np.pi * R**2 * density(R), 0, N, points=points, limit=200)
    m2, _ = quad(lambda R: 4 * np.pi * R**4 * density(R), 0, N, points=points, limit=200)
    assert norm == pytest.approx(1.0, abs=1e-9)
    assert m2 == pytest.approx(float(N), rel=1e-9)


@pytest.mark.parametrize("N", [3, 4, 5, 6, 7, 8, 10, 12])
def test_exact_density_matches_literal_sum(N):
    R = np.array([0.013, 0.37, 0.99, 1.0, 1.5, 2.0, 2.71, N - 2.2, N - 1.0, N - 0.3, N - 1e-3])
    R = R[(R > 0) & (R < N)]
    want = np.array([_mp_treloar_density(r, N) for r in R])
    np.testing.assert_allclose(end_to_end_density(R, N, model="exact"), want, rtol=1e-9)
    assert end_to_end_density(float(N), N, model="exact") == 0.0
    assert end_to_end_density(N + 1.0, N, model="exact") == 0.0


def _half_unit_of_last_digit(entry: str) -> float:
    """Half a unit in the last quoted digit of a value written like "3.10e-2"."""
    mantissa, exponent = entry.split("e")
    return 0.5 * 10.0 ** (int(exponent) - len(mantissa.split(".")[1]))


@pytest.mark.parametrize(
    "N,x,saddle,exact",
    [
        (4, 0.25, "3.10e-2", "2.49e-2"),
        (4, 0.5, "1.26e-2", "9.95e-3"),
        (4, 0.9, "3.0e-4", "2.2e-4"),
        (8, 0.5, "8.7e-4", "7.7e-4"),
    ],
)
def test_density_spot_values(N, x, saddle, exact):
    tol = 1 + 1e-9
    got_saddle = end_to_end_density(N * x, N)
    got_exact = end_to_end_density(N * x, N, model="exact")
    assert abs(got_saddle - float(saddle)) <= _half_unit_of_last_digit(saddle) * tol
    assert abs(got_exact - float(exact)) <= _half_unit_of_last_digit(exact) * tol


# ---------------------------------------------------------------------------------------------
# Loop closure (docs/model.md §6.5) and contact probability (§6.6)

CLOSURE_TABLE = [  # l, exact FJC, Gaussian, ratio
    (3, 0.03979, 0.06349, 0.627),
    (4, 0.03979, 0.04124, 0.965),
    (5, 0.02487, 0.02951, 0.843),
    (6, 0.01989, 0.02245, 0.886),
    (8, 0.01326, 0.01458, 0.910),
    (10, 0.00967, 0.01043, 0.927),
    (12, 0.00745, 0.00794, 0.939),
]


@pytest.mark.parametrize("l,exact,gauss,ratio", CLOSURE_TABLE)
def test_loop_closure_table(l, exact, gauss, ratio):
    e = loop_closure_density(l, model="exact")
    g = loop_closure_density(l)
    assert abs(e - exact) <= 5e-6
    assert abs(g - gauss) <= 5e-6
    assert abs(e / g - ratio) <= 5e-4
    # the exact closure is the R -> 0 limit of the exact density
    assert e == pytest.approx(_mp_treloar_density(1e-9, l), rel=1e-7)


def test_loop_closure_l4_is_one_over_8pi_and_arrays():
    assert loop_closure_density(4, model="exact") == pytest.approx(1 / (8 * np.pi), rel=1e-14)
    ls = np.array([3.0, 4.0, 12.0])
    np.testing.assert_allclose(loop_closure_density(ls), (3 / (2 * np.pi * ls)) ** 1.5, rtol=1e-14)
    with pytest.raises(GelbotsInputError, match="l"):
        loop_closure_density(2, model="exact")
    with pytest.raises(GelbotsInputError, match="closure_model"):
        loop_closure_density(4, model="nope")


def test_contact_probability_examples():
    # docs/model.md §6.6: n = l = 4, lam_bar = 1 (R = 2 b)
    assert _gaussian_contact(2.0, 4, 4) == pytest.approx(0.0551, abs=5e-5)
    assert contact_probability(2.0, 4, 4) == pytest.approx(0.0697, abs=5e-5)


def test_contact_probability_gaussian_limit():
    # At R = 0 both densities are exactly Gaussian; for long chains at small x the saddle ratio
    # approaches the Gaussian closed form.
    for n, l in [(4, 4), (7, 3), (20, 10)]:
        assert contact_probability(0.0, n, l) == pytest.approx(
            _gaussian_contact(0.0, n, l), rel=1e-13
        )
    R = np.array([0.0, 5.0, 10.0, 20.0])
    np.testing.assert_allclose(
        contact_probability(R, 1000, 1000), _gaussian_contact(R, 1000, 1000), rtol=3e-3
    )


def test_contact_probability_is_log_ratio():
    R = np.array([0.5, 1.7, 3.2, 3.99])
    for d, c in MODELS:
        want = (
            end_to_end_density(R, 4, model=d)
            * loop_closure_density(6, model=c)
            / end_to_end_density(R, 10, model=d)
        )
        np.testing.assert_allclose(
            contact_probability(R, 4, 6, density_model=d, closure_model=c), want, rtol=1e-12
        )


# ---------------------------------------------------------------------------------------------
# Steady unfolded fraction (report eq. 6, docs/model.md §6.7)

P_U_TABLE = {  # gamma0/b: p_U at lam_bar = 1.0, 1.2, 1.4, 1.6, 1.8, 1.9 (n = l = 4, kappa = 1e4)
    0.25: ["0.0022", "0.0034", "0.0061", "0.016", "0.13", "0.86"],
    0.5: ["0.0035", "0.0062", "0.014", "0.052", "0.65", "0.999"],
    1.0: ["0.0086", "0.020", "0.068", "0.40", "0.996", "1.0"],
    2.0: ["0.050", "0.19", "0.66", "0.99", "1.0", "1.0"],
}
LAMBDAS = [1.0, 1.2, 1.4, 1.6, 1.8, 1.9]


@pytest.mark.parametrize("gamma", sorted(P_U_TABLE))
def test_steady_state_table(gamma):
    p = unfolded_fraction_steady(np.array(LAMBDAS), 4, 4, gamma, 1e4)
    for value, entry in zip(p, P_U_TABLE[gamma], strict=True):
        if entry == "1.0":
            assert value > 0.9995
        else:
            decimals = len(entry.split(".")[1])
            assert abs(value - float(entry)) <= 0.5 * 10.0**-decimals * (1 + 1e-9), (
                gamma,
                entry,
                value,
            )


def test_steady_state_against_rates():
    lam = np.linspace(0.5, 1.95, 12)
    R = lam * 2.0
    for d, c in MODELS:
        kr = rupture_rate(R, 4, 0.7, k_r0=3.0)
        kf = refolding_rate(R, 4, 4, 1e4, k_r0=3.0, density_model=d, closure_model=c)
        p = unfolded_fraction_steady(lam, 4, 4, 0.7, 1e4, density_model=d, closure_model=c)
        np.testing.assert_allclose(p, kr / (kr + kf), rtol=1e-12)
        # report eq. (6) written literally
        lit = 1 / (
            1
            + 1e4
            * contact_probability(R, 4, 4, density_model=d, closure_model=c)
            * np.exp(-0.7 * fjc_force(R, 4))
        )
        np.testing.assert_allclose(p, lit, rtol=1e-12)


def test_steady_state_limits_and_broadcasting():
    # -> 1 at and beyond full extension, no NaN; l = 0 means no loop (p_U = 0)
    lam = np.array([2.0 * (1 - 1e-12), 2.0, 3.0])
    p = unfolded_fraction_steady(lam, 4, 4, 1.0, 1e4)
    assert np.all(p == 1.0)
    p = unfolded_fraction_steady(
        np.ones((3, 1)), 4.0, np.array([0.0, 4.0]), np.array([[0.5], [1.0], [2.0]]), 1e4
    )
    assert p.shape == (3, 2)
    assert np.all(p[:, 0] == 0.0) and np.all(p[:, 1] > 0)
    for d, c in MODELS:
        p = unfolded_fraction_steady(np.linspace(0, 3, 61), 4, 4, 1.0, 1e4, d, c)
        assert np.all(np.isfinite(p)) and np.all((p >= 0) & (p <= 1))


@settings(max_examples=60, deadline=None)
@given(
    n=st.floats(3.0, 60.0),  # eq. (6.2) is not monotone for n < ~2.6
    l=st.floats(0.5, 60.0),
    gamma=st.floats(0.01, 5.0),
    log_kappa=st.floats(0.0, 7.0),
)
def test_steady_state_monotonic_and_saturates(n, l, gamma, log_kappa):
    lam = np.linspace(0.0, math.sqrt(n) * (1 - 1e-10), 400)
    p = unfolded_fraction_steady(lam, n, l, gamma, 10.0**log_kappa)
    assert np.all(np.isfinite(p))
    assert np.all(np.diff(p) >= -1e-15)
    assert p[-1] > 1 - 1e-9


@pytest.mark.parametrize("d,c", MODELS)
def test_steady_state_monotonic_exact_models(d, c):
    for n in (4, 5, 8):
        lam = np.linspace(0.0, math.sqrt(n) * (1 - 1e-10), 800)
        p = unfolded_fraction_steady(lam, n, 4, 0.25, 1e4, d, c)
        assert np.all(np.diff(p) >= -1e-15)
        assert p[-1] > 1 - 1e-9


def test_model_validation():
    with pytest.raises(GelbotsInputError, match="density_model"):
        unfolded_fraction_steady(1.0, 4, 4, 1.0, 1e4, density_model="gauss")
    with pytest.raises(GelbotsInputError, match="closure_model"):
        contact_probability(1.0, 4, 4, closure_model="saddle")
    with pytest.raises(GelbotsInputError, match="n"):
        unfolded_fraction_steady(1.0, 4.5, 4, 1.0, 1e4, density_model="exact")
    with pytest.raises(GelbotsInputError, match="N"):
        end_to_end_density(1.0, np.array([4, 5]), model="exact")
    # integral floats (as stored in GelMaterial) are accepted by the exact models
    assert unfolded_fraction_steady(1.0, 4.0, 4.0, 1.0, 1e4, "exact", "exact") == pytest.approx(
        unfolded_fraction_steady(1.0, 4, 4, 1.0, 1e4, "exact", "exact"), rel=1e-15
    )


# ---------------------------------------------------------------------------------------------
# Kinetic update (report eq. 1, docs/model.md §6.2)

KIN = dict(n=4, l=4, gamma_over_b=1.0, kappa=1e4, k_r0=0.5)


def test_update_dt_zero_is_identity_and_big_dt_is_steady():
    p0 = np.array([0.0, 0.3, 1.0])
    lam = np.array([1.2, 1.6, 1.99999999])
    np.testing.assert_array_equal(unfolded_fraction_update(p0, lam, 0.0, **KIN), p0)
    steady = unfolded_fraction_steady(lam, 4, 4, 1.0, 1e4)
    np.testing.assert_allclose(
        unfolded_fraction_update(p0, lam, 1e6, **KIN), steady, rtol=1e-14, atol=1e-300
    )


def test_update_iterated_converges_and_composes():
    for d, c in MODELS:
        # slow bonds (k_r0 = 1e-3): relaxation over many steps
        kw = dict(KIN, k_r0=1e-3, density_model=d, closure_model=c)
        lam = np.array([1.0, 1.5, 1.8])
        steady = unfolded_fraction_steady(lam, 4, 4, 1.0, 1e4, d, c)
        p = np.zeros(3)
        for step in range(200):
            p = unfolded_fraction_update(p, lam, 1.0, **kw)
            if step == 0:
                assert abs(p[0] - steady[0]) > 1e-3  # not there after one step
        np.testing.assert_allclose(p, steady, rtol=1e-10)
        once = unfolded_fraction_update(0.9, lam, 700.0, **kw)
        twice = unfolded_fraction_update(
            unfolded_fraction_update(0.9, lam, 300.0, **kw), lam, 400.0, **kw
        )
        np.testing.assert_allclose(once, twice, rtol=1e-12)


def test_update_matches_ode_integration():
    lam, p0, T = 1.55, 0.8, 0.9
    R = lam * 2.0
    kr = rupture_rate(R, 4, 1.0, k_r0=KIN["k_r0"])
    kf = refolding_rate(R, 4, 4, 1e4, k_r0=KIN["k_r0"])
    sol = solve_ivp(lambda t, p: kr * (1 - p) - kf * p, (0, T), [p0], rtol=1e-11, atol=1e-13)
    assert unfolded_fraction_update(p0, lam, T, **KIN) == pytest.approx(sol.y[0, -1], rel=1e-8)


def test_update_no_overflow_near_full_extension():
    lam = 2.0 * (1 - np.logspace(-3, -13, 11))
    for dt in (0.0, 1e-12, 1e-3, 1e12):
        with np.errstate(over="raise", invalid="raise", divide="raise"):
            p = unfolded_fraction_update(0.2, lam, dt, **KIN)
        assert np.all(np.isfinite(p))
        if dt > 1e-3:
            assert np.all(p > 0.999)


# ---------------------------------------------------------------------------------------------
# JAX: jit, grad, numpy agreement


# Compiling these kernels takes seconds on a CPU: one jit per test, values and gradients of
# every kernel of the test together.
EDGE_LAMBDAS = [0.0, 2.0 * (1 - 1e-12), 2.0, 3.0]
FD_LAMBDAS = [0.3, 0.9, 1.0, 1.3, 1.5, 1.7, 1.85, 1.95]


def _check_values_and_gradients(kernels):
    """jit(vmap(value_and_grad)) of each kernel vs its numpy evaluation and central differences."""
    lam = np.array(FD_LAMBDAS + EDGE_LAMBDAS)

    @jax.jit
    def values_and_grads(x):
        return [jax.vmap(jax.value_and_grad(f))(x) for f in kernels]

    k = len(FD_LAMBDAS)
    h = 1e-6
    for f, (values, grads) in zip(kernels, values_and_grads(jnp.asarray(lam)), strict=True):
        assert isinstance(values, jax.Array)
        values, grads = np.asarray(values), np.asarray(grads)
        np.testing.assert_allclose(values, f(lam), rtol=1e-12, atol=1e-300)
        assert np.all(np.isfinite(grads))  # also at R = 0, full extension and beyond
        fd = (f(lam[:k] + h) - f(lam[:k] - h)) / (2 * h)
        np.testing.assert_allclose(grads[:k], fd, rtol=1e-6, atol=1e-9)
        assert np.all(grads[k + 1 :] == 0.0)  # x_n is clamped at 1 - 1e-12


@pytest.mark.slow
def test_jax_saddle_steady_state_and_update_jit_grad():
    def steady(x):
        return unfolded_fraction_steady(x, 4, 4, 1.0, 1e4)

    def update(x):
        return unfolded_fraction_update(0.3, x, 0.01, **KIN)

    _check_values_and_gradients([steady, update])


def test_jax_exact_models_jit_grad():
    def steady(x):
        return unfolded_fraction_steady(x, 4, 4, 1.0, 1e4, "exact", "exact")

    _check_values_and_gradients([steady])
