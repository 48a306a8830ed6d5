"""Single-chain statistics and bond kinetics of strands with force-sensitive loops (report eqs. 1-6).

A network strand has n + l Kuhn segments of length b; when its two reactive sites are bound,
l of them form a loop and only n carry load (docs/model.md §6.1). This module gives

* the freely-jointed-chain (FJC) force, report eqs. (3)-(4);
* the end-to-end density P_N(R): the saddle-point form of report eq. (5) (with the report's typo
  fixed: csch acts on beta = L^-1(x), docs/model.md eq. 6.2) or the exact Rayleigh/Treloar sum
  (docs/model.md eq. 6.3);
* the loop-closure density P_l(0) (docs/model.md §6.5) and the contact probability
  P_c = P_n(R) P_l(0) / P_{n+l}(R) (report, after eq. 5; docs/model.md §6.6);
* the Bell rupture rate and the refolding rate (report eq. 2);
* the steady unfolded fraction p_U (report eq. 6, docs/model.md eq. 6.1) and the exact exponential
  update of report eq. (1) over a step with frozen R (docs/model.md §6.2).

Units: lengths in Kuhn lengths b unless a ``b`` argument is given (then R and b share a unit);
densities in b^-3; rates in units of k_r0. Every function is vectorised and pure; numpy in gives
numpy out, JAX arrays or tracers in give JAX out (jit/grad/vmap safe: every piecewise branch is
fed only values it is valid for, so no NaN or inf appears in values or derivatives).
The "exact" models need integer segment numbers given as plain Python numbers (they set the
number of terms of a sum); the "saddle" and "gaussian" models accept arrays.
"""

from __future__ import annotations

import math
import operator

import numpy as np

from gelbots.errors import GelbotsInputError, require_choice
from gelbots.physics._xp import array_namespace
from gelbots.physics.langevin import inverse_langevin, langevin_derivative
from gelbots.physics.material import CLOSURE_MODELS, DENSITY_MODELS

# Largest relative extension x_n used by the steady state: p_U -> 1 there (docs/model.md §6.2).
X_MAX = 1.0 - 1e-12
# Below this x, ln(L^-1(x)/x) uses its series ln 3 + ln(1 + 3x^2/5 + 99x^4/175).
_SERIES_X = 1e-4
# Below this beta, ln(sinh(beta)/beta) uses its series (docs/model.md §6.4).
_SMALL_BETA = 1e-3
# Cap on ln(total rate/k_r0) in the kinetic update: exp(300) ~ 2e130, so rate * dt stays finite
# for any realistic dt and the decay factor is 0 for any dt > 1e-120 / k_r0 anyway.
_MAX_LOG_RATE = 300.0
_LN2 = math.log(2.0)


# ---------------------------------------------------------------------------------------------
# Validation helpers (plain Python: model names and segment counts are static).


def _static_int(name: str, value, minimum: int, model: str) -> int:
    """``value`` as a Python int >= minimum, for models whose sums depend on it."""
    try:
        as_float = float(value)
    except (TypeError, ValueError):
        raise GelbotsInputError(
            f"{name} = {value!r} must be a plain Python number for the {model!r} model"
        ) from None
    if not as_float.is_integer() or as_float < minimum:
        raise GelbotsInputError(
            f"{name} = {value!r} must be an integer >= {minimum} for the {model!r} model"
        )
    try:
        return operator.index(value)
    except TypeError:
        return int(as_float)


# ---------------------------------------------------------------------------------------------
# FJC force (report eqs. 3-4)


def fjc_force(R, n, b=1.0):
    """Dimensionless FJC force b F_n / kT = L^-1(R / (n b)) (report eqs. 3-4).

    Parameters
    ----------
    R : array_like
        End-to-end distance, same length unit as ``b``, any shape, 0 <= R < n b.
    n : array_like
        Kuhn segments of the load-bearing chain, broadcastable with ``R``.
    b : float or array_like, optional
        Kuhn length (default 1: R in units of b).

    Returns
    -------
    array
        b F / kT, broadcast shape; +inf for R >= n b.
    """
    xp = array_namespace(R, n, b)
    x = xp.asarray(R, dtype=float) / (xp.asarray(n, dtype=float) * b)
    return inverse_langevin(x)  # report eq. (3)


# ---------------------------------------------------------------------------------------------
# End-to-end densities (report eq. 5 / docs/model.md eqs. 6.2, 6.3)


def _log_saddle_at(x, beta, N, b, xp):
    """ln P_N from docs/model.md eq. (6.2) at relative extension 0 <= x < 1 with beta = L^-1(x)."""
    # Prefactor beta^2 / (x [1 - (beta csch beta)^2]^(1/2)): since
    # 1 - (beta csch beta)^2 = beta^2 L'(beta), it equals (beta/x) / sqrt(L'(beta)), where
    # L'(beta) = 1/3 - beta^2/15 + ... and beta/x = 3 (1 + 3x^2/5 + ...) (no 0/0 at x -> 0).
    tiny = x < _SERIES_X
    xt = xp.where(tiny, x, 0.0)
    log_beta_over_x_series = math.log(3.0) + xp.log1p(xt * xt * (0.6 + xt * xt * 99.0 / 175.0))
    xb = xp.where(tiny, 0.5, x)
    bb = xp.where(tiny, 1.0, beta)
    log_beta_over_x = xp.where(tiny, log_beta_over_x_series, xp.log(bb) - xp.log(xb))
    log_prefactor = log_beta_over_x - 0.5 * xp.log(langevin_derivative(beta))
    # N [ln(sinh(beta)/beta) - x beta] without forming sinh(beta)^N (overflow near x -> 1):
    # ln(sinh b / b) = b + ln(1 - e^(-2b)) - ln 2 - ln b, so the bracket is
    # b (1 - x) + ln(1 - e^(-2b)) - ln 2 - ln b.
    small = beta < _SMALL_BETA
    bs = xp.where(small, beta, 0.0)
    bracket_small = bs * bs * (1.0 / 6.0 - bs * bs / 180.0) - x * bs
    bl = xp.where(small, 1.0, beta)
    bracket_large = bl * (1.0 - x) + xp.log1p(-xp.exp(-2.0 * bl)) - _LN2 - xp.log(bl)
    bracket = xp.where(small, bracket_small, bracket_large)
    # report eq. (5) with csch acting on beta, docs/model.md eq. (6.2)
    return log_prefactor - 1.5 * xp.log(2.0 * np.pi * N * b * b) + N * bracket


def _log_density_saddle(R, N, b, xp):
    """ln P_N(R) from docs/model.md eq. (6.2), evaluated in log space for every x < 1."""
    R = xp.asarray(R, dtype=float)
    N = xp.asarray(N, dtype=float)
    x = xp.abs(R) / (N * b)
    inside = x < 1.0
    xs = xp.where(inside, x, 0.5)
    log_p = _log_saddle_at(xs, inverse_langevin(xs), N, b, xp)
    return xp.where(inside, log_p, -xp.inf)


def _treloar_first_interval_coefficients(N: int) -> list[int]:
    """Integer coefficients c_1..c_m of f(r) = sum_k (-1)^k C(N,k) (N-2k-r)^(N-2) on the first
    interval 0 <= r < r1 (all k < N/2 active); f(0) = 0, so f(r)/r = sum_j c_j r^(j-1)."""
    m = N - 2
    coefficients = []
    for j in range(1, m + 1):
        c = 0
        for k in range((N + 1) // 2):  # k < N/2
            a = N - 2 * k
            c += (-1) ** k * math.comb(N, k) * math.comb(m, j) * a ** (m - j) * (-1) ** j
        coefficients.append(c)
    return coefficients


def _log_density_exact(R, N: int, b, xp):
    """ln P_N(R) from the exact Rayleigh/Treloar FJC sum, docs/model.md eq. (6.3); integer N >= 3.

    f(r) = sum_{k} (-1)^k C(N,k) (N - 2k - r)_+^(N-2), r = R/b, and
    P_N = f(r) / (2^(N+1) pi (N-2)! b^3 r). Three pieces keep it accurate: on the first
    interval [0, r1) (r1 = 1 for odd N, 2 for even N) f(r)/r is an exact polynomial (no 0/0 at
    r = 0); on the last interval [N-2, N) only k = 0 is active, so ln P is taken in log form;
    in between the sum is evaluated directly.
    """
    m = N - 2
    r = xp.abs(xp.asarray(R, dtype=float)) / b
    log_c = -((N + 1) * _LN2 + math.log(np.pi) + math.lgamma(N - 1)) - 3.0 * xp.log(
        xp.asarray(b, dtype=float)
    )
    r1 = 1.0 if N % 2 else 2.0
    last = float(N - 2)

    # first interval: f(r)/r as a polynomial (Horner)
    first = r < r1
    rf = xp.where(first, r, 0.0)
    q = 0.0
    for c in reversed(_treloar_first_interval_coefficients(N)):
        q = q * rf + float(c)
    q = xp.where(first, q, 1.0)
    log_first = xp.log(q)

    # middle intervals: direct sum
    middle = (r >= r1) & (r < last)
    rm = xp.where(middle, r, 0.5 * (r1 + last) if last > r1 else r1)
    f = 0.0
    for k in range((N + 1) // 2):
        d = (N - 2 * k) - rm
        dpos = xp.where(d > 0.0, d, 0.0)
        f = f + (-1) ** k * math.comb(N, k) * dpos**m
    f = xp.where(middle & (f > 0.0), f, 1.0)
    log_middle = xp.log(f) - xp.log(rm)

    # last interval: f = (N - r)^(N-2)
    tail = (r >= last) & (r >= r1) & (r < N)
    rt = xp.where(tail, r, 0.5 * (last + N))
    log_tail = m * xp.log(N - rt) - xp.log(rt)

    log_f_over_r = xp.where(first, log_first, xp.where(middle, log_middle, log_tail))
    return xp.where(r < N, log_c + log_f_over_r, -xp.inf)  # docs/model.md eq. (6.3)


def log_end_to_end_density(R, N, b=1.0, model="saddle"):
    """Natural log of the FJC end-to-end density P_N(R).

    Parameters
    ----------
    R : array_like
        End-to-end distance (same unit as ``b``), any shape, R >= 0.
    N : array_like or int
        Kuhn segments of the chain, broadcastable with ``R`` for ``"saddle"``; a Python integer
        N >= 3 for ``"exact"``.
    b : float, optional
        Kuhn length (default 1: R in units of b).
    model : {"saddle", "exact"}
        ``"saddle"``: report eq. (5) with csch acting on beta = L^-1(x) (docs/model.md eq. 6.2), in
        log space (finite for every x = R/(N b) < 1; not exactly normalised for short chains,
        e.g. 1.283 at N = 4). ``"exact"``: Rayleigh/Treloar sum (docs/model.md eq. 6.3), normalised,
        accurate for N up to about 25.

    Returns
    -------
    array
        ln(P_N(R)) with P_N in (length unit)^-3 (b^-3 for b = 1), broadcast shape; -inf for
        R >= N b.
    """
    require_choice("density_model", model, DENSITY_MODELS)
    xp = array_namespace(R, N, b)
    if model == "exact":
        return _log_density_exact(R, _static_int("N", N, 3, "exact"), b, xp)
    return _log_density_saddle(R, N, b, xp)


def end_to_end_density(R, N, b=1.0, model="saddle"):
    """FJC end-to-end density P_N(R) = exp(:func:`log_end_to_end_density`).

    Parameters
    ----------
    R, N, b, model
        As for :func:`log_end_to_end_density`.

    Returns
    -------
    array
        P_N(R) in (length unit)^-3 (b^-3 for b = 1), broadcast shape; 0 for R >= N b.
    """
    log_p = log_end_to_end_density(R, N, b=b, model=model)
    return array_namespace(log_p).exp(log_p)


# ---------------------------------------------------------------------------------------------
# Loop closure and contact probability (docs/model.md §6.5, §6.6)


def _log_loop_closure(l, model, xp):
    if model == "exact":
        # R -> 0 limit of docs/model.md eq. (6.3): P_l(0) = -sum_{k<l/2} (-1)^k C(l,k) (l-2k)^(l-3)
        #                                                / (2^(l+1) pi (l-3)!)
        li = _static_int("l", l, 3, "exact")
        s = -sum(
            (-1) ** k * math.comb(li, k) * (li - 2 * k) ** (li - 3) for k in range((li + 1) // 2)
        )
        return math.log(s) - (li + 1) * _LN2 - math.log(np.pi) - math.lgamma(li - 2)
    la = xp.asarray(l, dtype=float)
    return 1.5 * (math.log(3.0 / (2.0 * np.pi)) - xp.log(la))  # (3/(2 pi l))^(3/2)


def loop_closure_density(l, model="gaussian"):
    """Loop-closure density P_l(0): density of the loop's two ends at zero separation.

    Parameters
    ----------
    l : array_like or int
        Kuhn segments in the loop. ``"gaussian"``: any shape, l > 0. ``"exact"``: a Python
        integer l >= 3 (l = 2 has no finite density at R = 0).
    model : {"gaussian", "exact"}
        ``"gaussian"``: (3/(2 pi l))^(3/2), the x -> 0 limit of report eq. (5) (default);
        ``"exact"``: R -> 0 limit of the exact FJC density (docs/model.md §6.5 table).

    Returns
    -------
    array or float
        b^3 P_l(0) (P_l(0) in b^-3), shape of ``l``.
    """
    require_choice("closure_model", model, CLOSURE_MODELS)
    xp = array_namespace(l)
    value = _log_loop_closure(l, model, xp)
    return math.exp(value) if model == "exact" else xp.exp(value)


def _log_contact(R, n, l, b, density_model, closure_model, xp):
    """ln(b^3 P_c) = ln P_n(R) + ln(b^3 P_l(0)) - ln P_{n+l}(R) (docs/model.md §6.6)."""
    if density_model == "exact":
        n = _static_int("n", n, 3, "exact")
        nl = n + _static_int("l", l, 0, "exact")
    else:
        nl = xp.asarray(n, dtype=float) + xp.asarray(l, dtype=float)
    log_pn = log_end_to_end_density(R, n, b=b, model=density_model)
    log_pnl = log_end_to_end_density(R, nl, b=b, model=density_model)
    return log_pn + _log_loop_closure(l, closure_model, xp) - log_pnl


def contact_probability(R, n, l, b=1.0, density_model="saddle", closure_model="gaussian"):
    """Dimensionless contact probability b^3 P_c(R) = b^3 P_n(R) P_l(0) / P_{n+l}(R).

    Report, after eq. (5); docs/model.md §6.6. Computed as a difference of logs. With Gaussian
    densities it reduces to (3/(2 pi))^(3/2) [(n+l)/(n l)]^(3/2) exp[-(3R^2/2)(1/n - 1/(n+l))].

    Parameters
    ----------
    R : array_like
        End-to-end distance (same unit as ``b``), any shape, 0 <= R < n b.
    n : array_like or int
        Load-bearing segments of the folded strand (broadcastable; Python int >= 3 for
        ``density_model="exact"``).
    l : array_like or int
        Loop segments, l > 0 (Python int for ``"exact"`` models; >= 3 for the exact closure).
    b : float, optional
        Kuhn length (default 1).
    density_model : {"saddle", "exact"}
        End-to-end density of the n- and (n+l)-segment chains.
    closure_model : {"gaussian", "exact"}
        Loop-closure density P_l(0).

    Returns
    -------
    array
        b^3 P_c, broadcast shape; 0 for R >= n b.
    """
    require_choice("density_model", density_model, DENSITY_MODELS)
    require_choice("closure_model", closure_model, CLOSURE_MODELS)
    xp = array_namespace(R, n, l, b)
    log_pc = _log_contact(R, n, l, b, density_model, closure_model, xp)
    return xp.exp(log_pc)


# ---------------------------------------------------------------------------------------------
# Rates (report eq. 2)


def rupture_rate(R, n, gamma_over_b, k_r0=1.0):
    """Bell rupture rate k_r = k_r0 exp[(gamma0/b) L^-1(R/(n b))] (report eq. 2), b = 1.

    Parameters
    ----------
    R : array_like
        End-to-end distance in Kuhn lengths b, any shape, 0 <= R < n.
    n : array_like
        Load-bearing segments (broadcastable).
    gamma_over_b : array_like
        Bell sensitivity gamma0/b (dimensionless, broadcastable).
    k_r0 : array_like, optional
        Rupture rate at zero force (sets the rate unit; default 1).

    Returns
    -------
    array
        k_r in the unit of ``k_r0``, broadcast shape. Grows without bound (overflowing to inf)
        as R -> n; :func:`unfolded_fraction_steady` and :func:`unfolded_fraction_update` avoid
        forming it.
    """
    xp = array_namespace(R, n, gamma_over_b, k_r0)
    return k_r0 * xp.exp(gamma_over_b * fjc_force(R, n))  # report eq. (2)


def refolding_rate(R, n, l, kappa, k_r0=1.0, density_model="saddle", closure_model="gaussian"):
    """Refolding (bond formation) rate k_f = k_f0 P_c(R), k_f0 = kappa k_r0 b^3 (report eq. 2).

    Parameters
    ----------
    R : array_like
        End-to-end distance in Kuhn lengths b, any shape.
    n, l : array_like or int
        Load-bearing and loop segments (see :func:`contact_probability`).
    kappa : array_like
        k_f0 / (k_r0 b^3), dimensionless, > 0.
    k_r0 : array_like, optional
        Zero-force rupture rate (rate unit; default 1).
    density_model, closure_model : str
        As for :func:`contact_probability`.

    Returns
    -------
    array
        k_f in the unit of ``k_r0``, broadcast shape.
    """
    pc = contact_probability(R, n, l, density_model=density_model, closure_model=closure_model)
    return kappa * k_r0 * pc


# ---------------------------------------------------------------------------------------------
# Unfolded fraction: steady state (report eq. 6) and kinetic update (report eq. 1)


def _log_rate_ratio(lam_bar, n, l, gamma_over_b, kappa, density_model, closure_model, extra=()):
    """z = ln(k_f / k_r) = ln kappa + ln(b^3 P_c) - (gamma0/b) L^-1(x_n), and ln(k_r/k_r0).

    R = lam_bar sqrt(n) b (affine 8-chain), x_n = R/(n b) clamped to [0, X_MAX].
    ``extra`` are further inputs of the caller that choose the array namespace.
    Returns (z, log_kr, l_is_zero, xp).
    """
    require_choice("density_model", density_model, DENSITY_MODELS)
    require_choice("closure_model", closure_model, CLOSURE_MODELS)
    xp = array_namespace(lam_bar, n, l, gamma_over_b, kappa, *extra)
    lam = xp.asarray(lam_bar, dtype=float)
    if density_model == "exact":
        n_static = _static_int("n", n, 3, "exact")
        n_arr = float(n_static)
    else:
        n_arr = xp.asarray(n, dtype=float)
    if closure_model == "exact" or density_model == "exact":
        l_min = 3 if closure_model == "exact" else 1
        l_safe = _static_int("l", l, l_min, "exact")
        l_zero = False
    else:
        l_arr = xp.asarray(l, dtype=float)
        l_zero = l_arr <= 0.0
        l_safe = xp.where(l_zero, 1.0, l_arr)
    x_n = xp.clip(xp.abs(lam) / xp.sqrt(n_arr), 0.0, X_MAX)
    R = x_n * n_arr  # R = lam_bar sqrt(n) b, clamped
    # ln(b^3 P_c) = ln P_n(R) + ln(b^3 P_l(0)) - ln P_{n+l}(R)  (docs/model.md §6.6)
    if density_model == "exact":
        beta_n = inverse_langevin(x_n)
        log_pn = _log_density_exact(R, n_static, 1.0, xp)
        log_pnl = _log_density_exact(R, n_static + l_safe, 1.0, xp)
    else:
        # One stacked L^-1 call for x_n and x_{n+l} = R/((n+l) b): half the traced graph.
        nl = n_arr + l_safe
        x_nl = R / nl
        x_n, x_nl, n_b, nl_b = xp.broadcast_arrays(x_n, x_nl, n_arr, nl)
        betas = inverse_langevin(xp.stack([x_n, x_nl]))
        beta_n = betas[0]
        log_pn = _log_saddle_at(x_n, beta_n, n_b, 1.0, xp)
        log_pnl = _log_saddle_at(x_nl, betas[1], nl_b, 1.0, xp)  # x_{n+l} < x_n < 1
    log_kr = gamma_over_b * beta_n  # ln(k_r / k_r0), report eq. (2)
    log_pc = log_pn + _log_loop_closure(l_safe, closure_model, xp) - log_pnl
    z = xp.log(xp.asarray(kappa, dtype=float)) + log_pc - log_kr  # ln(k_f / k_r)
    return z, log_kr, l_zero, xp


def unfolded_fraction_steady(
    lam_bar, n, l, gamma_over_b, kappa, density_model="saddle", closure_model="gaussian"
):
    """Steady-state unfolded fraction p_U (report eq. 6, docs/model.md eq. 6.1).

    p_U = {1 + kappa b^3 P_c(R) exp[-(gamma0/b) L^-1(x_n)]}^-1 with R = lam_bar sqrt(n) b
    (affine 8-chain) and x_n = lam_bar / sqrt(n), clamped to 1 - 1e-12 (p_U -> 1 there).
    Evaluated as p_U = exp(-softplus(z)), z = ln(k_f/k_r), which never overflows.

    Parameters
    ----------
    lam_bar : array_like
        Mean network stretch lambda_bar (dimensionless), any shape, >= 0.
    n : array_like or int
        Load-bearing Kuhn segments of a folded strand (broadcastable; Python integer >= 3 for
        ``density_model="exact"``).
    l : array_like or int
        Kuhn segments in the loop (broadcastable; Python integer for the "exact" models,
        >= 3 for ``closure_model="exact"``). Where l = 0 (no loop, Gaussian models) p_U = 0.
    gamma_over_b : array_like
        Bell sensitivity gamma0/b (dimensionless, broadcastable).
    kappa : array_like
        k_f0 / (k_r0 b^3), dimensionless, > 0 (broadcastable).
    density_model : {"saddle", "exact"}
        End-to-end density (report eq. 5 saddle point, or exact FJC).
    closure_model : {"gaussian", "exact"}
        Loop-closure density P_l(0).

    Returns
    -------
    array
        p_U in [0, 1], broadcast shape.
    """
    z, _, l_zero, xp = _log_rate_ratio(
        lam_bar, n, l, gamma_over_b, kappa, density_model, closure_model
    )
    p_u = xp.exp(-xp.logaddexp(0.0, z))  # 1/(1 + e^z), report eq. (6)
    return xp.where(l_zero, 0.0, p_u)


def unfolded_fraction_update(
    p_u,
    lam_bar,
    dt,
    n,
    l,
    gamma_over_b,
    kappa,
    k_r0,
    density_model="saddle",
    closure_model="gaussian",
):
    """Advance p_U over a step dt with R frozen, exactly (report eq. 1, docs/model.md §6.2).

    p(t + dt) = p_inf + (p(t) - p_inf) exp[-(k_r + k_f) dt], p_inf = k_r / (k_r + k_f) (the
    steady state of :func:`unfolded_fraction_steady`). The total rate
    k_r + k_f = k_r0 exp[(gamma0/b) L^-1(x_n) + softplus(ln(k_f/k_r))] is formed in log space
    and capped at about 1e130 k_r0, so the decay factor is 0 (not NaN) when it is huge and 1
    for dt = 0. Unconditionally stable.

    Parameters
    ----------
    p_u : array_like
        Unfolded fraction at time t, in [0, 1], broadcastable.
    lam_bar : array_like
        Mean network stretch lambda_bar during the step (frozen), >= 0.
    dt : array_like
        Time step (same time unit as 1/k_r0), >= 0.
    n, l, gamma_over_b, kappa, density_model, closure_model
        As for :func:`unfolded_fraction_steady`.
    k_r0 : array_like
        Zero-force rupture rate (1/time), > 0.

    Returns
    -------
    array
        p_U(t + dt) in [0, 1], broadcast shape.
    """
    z, log_kr, l_zero, xp = _log_rate_ratio(
        lam_bar, n, l, gamma_over_b, kappa, density_model, closure_model, (p_u, dt, k_r0)
    )
    p_inf = xp.where(l_zero, 0.0, xp.exp(-xp.logaddexp(0.0, z)))
    # ln((k_r + k_f)/k_r0) = ln k_r + ln(1 + k_f/k_r)
    log_total = xp.minimum(log_kr + xp.logaddexp(0.0, z), _MAX_LOG_RATE)
    decay = xp.exp(-(k_r0 * xp.exp(log_total)) * dt)
    return p_inf + (xp.asarray(p_u, dtype=float) - p_inf) * decay  # docs/model.md §6.2
