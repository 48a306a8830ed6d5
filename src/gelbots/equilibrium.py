"""Homogeneous equilibrium swelling: all roots, branches, hysteresis (report Fig. 4).

Free swelling solves the isotropic stress balance (docs/model.md §9.1)

    sigma(lam) = c0 (phi/phi0) zeta_eff lam^2 - c0 zeta0_eff phi/(2 phi0) - pi_FH(phi, T) = 0,
    phi = phi0/lam^3,

for the stretch lam relative to the as-prepared state. With loops and the steady-state unfolded
fraction p_U(lam) (report eq. 6) several roots can coexist; they are found by a sign scan on a
fine logarithmic grid of lam, then a bracketing solve in every bracket whose two ends are finite
(Chandrupatla's method, vectorised over all brackets and temperatures, from
``scipy.optimize.elementwise.find_root``; :func:`scipy.optimize.brentq` per bracket on older
scipy), and each root is verified (|sigma| small compared with its terms), so a pole or an
overflow can never produce a root.

Stability: sigma > 0 is tension and a tensile gel shrinks (relaxational dynamics, docs/model.md eq.
2.1: d lam/dt has the sign of -sigma), so a root is **stable when d sigma/d lam > 0** (equivalently
d sigma/d phi < 0). Because sigma -> -inf as phi -> 1 and sigma > 0 at large stretch, the roots
alternate stable / unstable / stable from the collapsed end.

Free swelling also takes an extra constant term of chi0, ``chi_shift``: chi_SP Z_ss of a
photo-gel under steady uniform light (:meth:`gelbots.physics.light.PhotoParameters.
steady_chi_shift`, light eq. 2), which moves the transition down by about
chi_shift / |dchi0/dT|.

Also: laterally constrained swelling (gel bonded to a rigid substrate, docs/model.md §9.2) and
swelling under a uniaxial stress (docs/model.md §9.3). Stresses in kT/v0, temperatures in °C.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from scipy.optimize import brentq

from gelbots.errors import GelbotsInputError, SimulationError
from gelbots.physics.flory_huggins import chi0, osmotic_pressure, osmotic_pressure_chi
from gelbots.physics.material import GelMaterial
from gelbots.physics.stress import (
    elastic_isotropic_stress,
    principal_stress,
    strand_extension_limit,
)

#: Points of the logarithmic stretch grid used to bracket roots.
DEFAULT_GRID_POINTS = 2400
#: Largest polymer fraction considered: lam > (phi0/PHI_MAX)^(1/3).
PHI_MAX = 0.99
#: Smallest polymer fraction considered for neo-Hookean strands (no extensibility limit).
PHI_MIN_GAUSSIAN = 1e-5
#: Stay this far (relative) below the extensibility limit of the longest strand.
LIMIT_MARGIN = 1e-9
#: A refined root is accepted only if |sigma| <= ROOT_TOLERANCE * (|sigma_el| + |pi_FH|) there.
ROOT_TOLERANCE = 1e-8


@dataclass(frozen=True)
class SwellingRoot:
    """One homogeneous equilibrium.

    Attributes
    ----------
    lam : float
        Stretch relative to the as-prepared state (free swelling: isotropic stretch; laterally
        constrained: the free stretch lam_z).
    phi : float
        Polymer volume fraction phi0 / J.
    stable : bool
        True when d sigma/d lam > 0 at the root (sigma rises through zero: a small expansion
        creates tension that pulls the gel back).
    slope : float
        d sigma / d lam at the root, kT/v0 (central difference).
    """

    lam: float
    phi: float
    stable: bool
    slope: float


@dataclass(frozen=True)
class Jump:
    """A discontinuous change of the gel size on a quasi-static cooling or heating path.

    Attributes
    ----------
    temperature_c : float
        First temperature of the grid on the new branch, °C.
    previous_temperature_c : float
        Last temperature of the grid on the old branch (its stable branch ends between the
        two), °C.
    lam_from, lam_to : float
        Stretch on the old branch at ``previous_temperature_c`` and on the new branch at
        ``temperature_c``.
    """

    temperature_c: float
    previous_temperature_c: float
    lam_from: float
    lam_to: float


@dataclass(frozen=True)
class SwellingBranches:
    """All free-swelling equilibria over a temperature grid, and the hysteresis paths.

    Roots are stored flat (one entry per root): ``root_temperature[k]``, ``root_lam[k]``,
    ``root_stable[k]``, ``root_branch[k]``. A branch (same ``root_branch`` id) is a continuous
    curve lam(T) of one stability; branches start or end where a stable and an unstable branch
    meet (a fold).

    Attributes
    ----------
    material : GelMaterial
        The gel.
    temperatures : ndarray, shape (n_T,)
        Temperature grid, °C, increasing.
    root_temperature, root_lam : ndarray, shape (n_roots,)
        Temperature (°C) and stretch of every root, sorted by temperature then stretch.
    root_stable : ndarray of bool, shape (n_roots,)
        Stability of every root (d sigma/d lam > 0).
    root_branch : ndarray of int, shape (n_roots,)
        Branch id of every root, 0, 1, ... in order of first appearance.
    cooling_lam : ndarray, shape (n_T,)
        Gel size on the quasi-static cooling path (start on the collapsed branch at the highest
        temperature, follow it while it exists, then jump), at ``temperatures``; NaN where no
        equilibrium was found.
    heating_lam : ndarray, shape (n_T,)
        Same for heating (start on the most swollen branch at the lowest temperature).
    cooling_jumps, heating_jumps : tuple of Jump
        Jumps in the order they happen (cooling: decreasing temperature).
    p_u : float or None
        The forced unfolded fraction, or None for the steady state.
    chi_shift : float
        The constant term added to chi0 (0: none; chi_SP Z_ss under steady light).
    """

    material: GelMaterial
    temperatures: np.ndarray
    root_temperature: np.ndarray
    root_lam: np.ndarray
    root_stable: np.ndarray
    root_branch: np.ndarray
    cooling_lam: np.ndarray
    heating_lam: np.ndarray
    cooling_jumps: tuple[Jump, ...]
    heating_jumps: tuple[Jump, ...]
    p_u: float | None = field(default=None)
    chi_shift: float = 0.0

    @property
    def n_branches(self) -> int:
        """Number of distinct branches."""
        return int(self.root_branch.max()) + 1 if self.root_branch.size else 0

    def roots_at(self, temperature_c: float) -> np.ndarray:
        """Stretches of all roots at one grid temperature (°C), increasing."""
        return self.root_lam[np.isclose(self.root_temperature, temperature_c, rtol=0, atol=1e-9)]

    def branch(self, branch_id: int) -> tuple[np.ndarray, np.ndarray, bool]:
        """(temperatures °C, stretches, stable) of one branch, in increasing temperature."""
        mask = self.root_branch == branch_id
        stable = bool(self.root_stable[mask][0]) if mask.any() else False
        return self.root_temperature[mask], self.root_lam[mask], stable


@dataclass(frozen=True)
class UniaxialState:
    """Equilibrium of a gel under a uniaxial true stress along x (docs/model.md §9.3).

    Attributes
    ----------
    lam_axial : float
        Stretch along the load, lam_x.
    lam_lateral : float
        Stretch of the two free lateral directions, lam_perp.
    phi : float
        Polymer fraction phi0 / (lam_x lam_perp^2).
    residual : float
        max(|sigma_xx - s|, |sigma_perp|) at the solution, kT/v0.
    """

    lam_axial: float
    lam_lateral: float
    phi: float
    residual: float


# ---------------------------------------------------------------------------------------------
# input validation


def _check_number(value, name: str, suffix: str = "") -> float:
    """``float(value)``, or GelbotsInputError ``"<name> = <value> must be a number<suffix>"``."""
    try:
        return float(value)
    except (TypeError, ValueError):
        raise GelbotsInputError(f"{name} = {value!r} must be a number{suffix}") from None


def _check_temperature(value, name: str = "temperature_c") -> float:
    t = _check_number(value, name, " (°C)")
    if not math.isfinite(t) or t <= -273.15:
        raise GelbotsInputError(f"{name} = {value!r} must be a finite temperature above -273.15 °C")
    return t


def _check_temperatures(values, name: str = "temperatures") -> np.ndarray:
    try:
        temps = np.asarray(values, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise GelbotsInputError(f"{name} must be a list of numbers (°C)") from None
    if temps.size == 0:
        raise GelbotsInputError(f"{name} is empty: give at least one temperature (°C)")
    if not np.all(np.isfinite(temps)) or np.any(temps <= -273.15):
        raise GelbotsInputError(f"{name} must be finite temperatures above -273.15 °C")
    return np.unique(temps)


def _check_p_u(p_u, material: GelMaterial):
    if p_u is None:
        return None
    value = _check_number(p_u, "p_u", " in [0, 1] or None")
    if not 0.0 <= value <= 1.0:
        raise GelbotsInputError(f"p_u = {p_u!r} must be in [0, 1]")
    return value


def _check_material(material) -> GelMaterial:
    if not isinstance(material, GelMaterial):
        raise GelbotsInputError(f"material must be a GelMaterial, got {type(material).__name__}")
    return material


def _check_inputs(material, temperature_c, p_u) -> tuple[GelMaterial, float, float | None]:
    """The checked (material, temperature in °C, forced p_U or None) of a solver."""
    material = _check_material(material)
    return material, _check_temperature(temperature_c), _check_p_u(p_u, material)


def _check_grid_points(points) -> int:
    if not isinstance(points, int | np.integer) or points < 16:
        raise GelbotsInputError(f"grid_points = {points!r} must be an integer >= 16")
    return int(points)


# ---------------------------------------------------------------------------------------------
# generic 1-D root machinery


def _log_grid(lo: float, hi: float, points: int, limited: bool) -> np.ndarray:
    """Logarithmic grid on (lo, hi), plus points crowding towards hi when hi is a strand limit."""
    grid = np.geomspace(lo, hi, points)
    if limited:
        # the residual rises like 1/(1 - x) at full extension: resolve it on a log scale in 1 - x
        gaps = np.geomspace(0.1, LIMIT_MARGIN, 60)
        extra = hi / (1.0 - LIMIT_MARGIN) * (1.0 - gaps)
        grid = np.union1d(grid, extra[(extra > lo) & (extra < hi)])
    return grid


def _brackets(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(row, i) of neighbouring finite grid values values[row, i], values[row, i+1] whose
    signs differ (an exact zero counts as positive, so it ends a bracket)."""
    finite = np.isfinite(values)
    positive = values >= 0.0
    change = finite[:, :-1] & finite[:, 1:] & (positive[:, :-1] != positive[:, 1:])
    return np.nonzero(change)


def _find_roots(residual, a, b, args):
    """Vectorised bracketing root solve: Chandrupatla (scipy.optimize.elementwise.find_root,
    scipy >= 1.15), else brentq bracket by bracket."""
    try:
        from scipy.optimize.elementwise import find_root
    except ImportError:  # pragma: no cover - old scipy
        find_root = None
    if find_root is not None:
        with np.errstate(all="ignore"):
            return find_root(residual, (a, b), args=args).x
    out = np.empty_like(a)
    for k in range(a.size):
        row_args = tuple(np.asarray(arg)[k] for arg in args)
        out[k] = brentq(
            lambda x, ra=row_args: float(residual(np.asarray(x), *ra)),
            a[k],
            b[k],
            xtol=1e-15,
            rtol=4 * np.finfo(float).eps,
            maxiter=200,
        )
    return out


def _refine(residual, scale, grid, values, args_per_row):
    """Refine every bracket of the scan and verify each root.

    ``residual(x, *args)`` and ``scale(x, *args)`` are vectorised; ``args_per_row`` holds one
    array per extra argument with one entry per row of ``values``. Returns (row, x, stable,
    slope) arrays of the verified roots, sorted by row then x. A bracket across a pole or an
    overflow converges to the discontinuity, where |residual| is not small: it is dropped.
    """
    rows, idx = _brackets(values)
    a, b = grid[idx], grid[idx + 1]
    fa, fb = values[rows, idx], values[rows, idx + 1]
    args = tuple(np.asarray(arg)[rows] for arg in args_per_row)
    x = np.where(fa == 0.0, a, np.where(fb == 0.0, b, np.nan))
    solve = np.isnan(x)
    if solve.any():
        x[solve] = _find_roots(residual, a[solve], b[solve], tuple(arg[solve] for arg in args))
    with np.errstate(all="ignore"):
        fx = residual(x, *args)
        ok = np.isfinite(fx) & (np.abs(fx) <= ROOT_TOLERANCE * scale(x, *args))
        h = 1e-6 * x
        slope = (residual(x + h, *args) - residual(x - h, *args)) / (2.0 * h)
    stable = fa < 0.0  # sigma rises through zero with increasing stretch
    order = np.lexsort((x[ok], rows[ok]))
    return rows[ok][order], x[ok][order], stable[ok][order], slope[ok][order]


# ---------------------------------------------------------------------------------------------
# free swelling


def free_swelling_bounds(
    material: GelMaterial, lam_max: float | None = None
) -> tuple[float, float]:
    """Search interval (lam_min, lam_max) for free-swelling roots.

    lam_min = (phi0/0.99)^(1/3) (phi < 0.99); lam_max = (1 - 1e-9) x the full-extension stretch
    of the longest strand present (:func:`gelbots.physics.stress.strand_extension_limit`), or
    (phi0/1e-5)^(1/3) for neo-Hookean strands, or the user cap ``lam_max`` if smaller.

    Parameters
    ----------
    material : GelMaterial
        The gel.
    lam_max : float or None
        Optional upper cap on the stretch.

    Returns
    -------
    (float, float)
        The open search interval of the isotropic stretch.
    """
    lo = (material.phi0 / PHI_MAX) ** (1.0 / 3.0)
    limit = strand_extension_limit(material)
    if math.isinf(limit):
        hi = (material.phi0 / PHI_MIN_GAUSSIAN) ** (1.0 / 3.0)
    else:
        hi = limit * (1.0 - LIMIT_MARGIN)
    if lam_max is not None:
        cap = _check_number(lam_max, "lam_max")
        if not cap > lo:
            raise GelbotsInputError(f"lam_max = {lam_max!r} must exceed lam_min = {lo:.4g}")
        hi = min(hi, cap)
    if not hi > lo:
        raise GelbotsInputError(
            f"n = {material.n!r}: the strands cannot stretch beyond lam = {limit:.4g}, below "
            f"the most collapsed state lam_min = {lo:.4g}; increase n or decrease phi0"
        )
    return lo, hi


class _FreeSwellingProblem:
    """Residual of the isotropic balance, with the T-independent elastic part cached on a grid."""

    def __init__(self, material, p_u, lam_max, grid_points, chi_shift=0.0):
        self.material = material
        self.p_u = p_u
        self.chi_shift = _check_number(chi_shift, "chi_shift")
        lo, hi = free_swelling_bounds(material, lam_max)
        limited = math.isfinite(strand_extension_limit(material)) and (
            lam_max is None or hi < float(lam_max)
        )
        self.grid = _log_grid(lo, hi, grid_points, limited)
        self.phi_grid = material.phi0 / self.grid**3
        with np.errstate(all="ignore"):
            self.elastic_grid = elastic_isotropic_stress(self.grid, material, p_u)

    def residual_grid(self, temperatures: np.ndarray) -> np.ndarray:
        """sigma on the (temperature, stretch) grid, shape (n_T, n_grid)."""
        pi = self._pressure(self.phi_grid[None, :], temperatures[:, None])
        return self.elastic_grid[None, :] - pi

    def _pressure(self, phi, temperature_c):
        """pi_FH at chi0(T) + chi_shift (report eq. 8, light eq. 2)."""
        chi = chi0(temperature_c) + self.chi_shift
        return osmotic_pressure_chi(phi, chi, self.material.chi1)

    def _parts(self, x, temperature_c):
        material = self.material
        with np.errstate(all="ignore"):
            el = elastic_isotropic_stress(x, material, self.p_u)
        pi = self._pressure(material.phi0 / x**3, temperature_c)
        return el, pi

    def residual(self, x, temperature_c):
        """sigma(x, T), vectorised."""
        el, pi = self._parts(x, temperature_c)
        return el - pi

    def scale(self, x, temperature_c):
        el, pi = self._parts(x, temperature_c)
        return np.abs(el) + np.abs(pi)

    def roots(self, temperatures: np.ndarray) -> list[tuple[SwellingRoot, ...]]:
        """All verified roots at each temperature (one tuple per temperature)."""
        values = self.residual_grid(temperatures)
        rows, x, stable, slope = _refine(
            self.residual, self.scale, self.grid, values, (temperatures,)
        )
        phi0 = self.material.phi0
        out: list[list[SwellingRoot]] = [[] for _ in temperatures]
        for r, xr, st, sl in zip(rows, x, stable, slope, strict=True):
            out[r].append(
                SwellingRoot(
                    lam=float(xr), phi=float(phi0 / xr**3), stable=bool(st), slope=float(sl)
                )
            )
        return [tuple(o) for o in out]


def free_swelling_roots(
    material: GelMaterial,
    temperature_c: float,
    *,
    p_u: float | None = None,
    lam_max: float | None = None,
    grid_points: int = DEFAULT_GRID_POINTS,
    chi_shift: float = 0.0,
) -> tuple[SwellingRoot, ...]:
    """All free-swelling equilibria at one temperature (docs/model.md §9.1, report Fig. 4).

    Scans sigma(lam) (:func:`gelbots.physics.stress.free_swelling_residual`) on a logarithmic
    grid of ``grid_points`` stretches in :func:`free_swelling_bounds`, brackets every sign change
    between two finite values, refines it (Chandrupatla / brentq, to about 1e-15 relative) and
    keeps it only if |sigma| is below 1e-8 of its terms there.

    Parameters
    ----------
    material : GelMaterial
        The gel.
    temperature_c : float
        Temperature in °C.
    p_u : float or None
        Forced constant unfolded fraction in [0, 1]; None = steady state p_U(lam) (report eq. 6).
    lam_max : float or None
        Optional cap on the stretch searched.
    grid_points : int
        Points of the bracketing grid (two roots closer than a grid step are missed).
    chi_shift : float
        Constant added to chi0 (e.g. chi_SP Z_ss of steady light, light eq. 2).

    Returns
    -------
    tuple of SwellingRoot
        In increasing lam; stable ones have d sigma/d lam > 0.
    """
    material, t, p_u = _check_inputs(material, temperature_c, p_u)
    problem = _FreeSwellingProblem(
        material, p_u, lam_max, _check_grid_points(grid_points), chi_shift
    )
    return problem.roots(np.array([t]))[0]


def free_swelling_stretch(
    material: GelMaterial,
    temperature_c: float,
    *,
    branch: Literal["swollen", "collapsed"] = "swollen",
    p_u: float | None = None,
    lam_max: float | None = None,
    chi_shift: float = 0.0,
) -> float:
    """Stretch of the most swollen (or most collapsed) stable free-swelling equilibrium.

    Parameters
    ----------
    material : GelMaterial
        The gel.
    temperature_c : float
        Temperature in °C.
    branch : {"swollen", "collapsed"}
        Which stable root to return when there are several.
    p_u : float or None
        Forced unfolded fraction; None = steady state.
    lam_max : float or None
        Optional cap on the stretch searched.
    chi_shift : float
        Constant added to chi0 (light eq. 2).

    Returns
    -------
    float
        Isotropic stretch lam.
    """
    if branch not in ("swollen", "collapsed"):
        raise GelbotsInputError(f"branch = {branch!r} is not one of swollen, collapsed")
    roots = free_swelling_roots(
        material, temperature_c, p_u=p_u, lam_max=lam_max, chi_shift=chi_shift
    )
    stable = [r.lam for r in roots if r.stable]
    if not stable:
        raise SimulationError(
            f"no stable free-swelling equilibrium at {temperature_c} °C below lam_max"
        )
    return max(stable) if branch == "swollen" else min(stable)


# ---------------------------------------------------------------------------------------------
# branches and hysteresis


def _link(prev, cur) -> dict[int, int]:
    """Map indices of roots ``cur`` to indices of roots ``prev`` on the same branch.

    ``prev`` and ``cur`` are lists of (lam, stable) sorted by lam, at neighbouring temperatures.
    When the counts differ by 2m, m adjacent (stable, unstable) pairs appeared or vanished (folds):
    the pairs whose removal gives the closest in-order match are left unlinked.
    """
    if not prev or not cur:
        return {}
    longer, shorter = (prev, cur) if len(prev) >= len(cur) else (cur, prev)
    diff = len(longer) - len(shorter)
    best, best_cost = None, math.inf
    if diff % 2 == 0:
        m = diff // 2
        for starts in itertools.combinations(range(len(longer) - 1), m):
            if any(b - a < 2 for a, b in itertools.pairwise(starts)):
                continue
            removed = {s for a in starts for s in (a, a + 1)}
            kept = [i for i in range(len(longer)) if i not in removed]
            if any(longer[k][1] != shorter[i][1] for i, k in enumerate(kept)):
                continue
            cost = sum(abs(longer[k][0] - shorter[i][0]) for i, k in enumerate(kept))
            if cost < best_cost:
                best, best_cost = kept, cost
    if best is None:  # odd difference or inconsistent stabilities: nearest same-stability
        pairs = sorted(
            (abs(p[0] - c[0]), i, j)
            for i, p in enumerate(prev)
            for j, c in enumerate(cur)
            if p[1] == c[1]
        )
        used_i, used_j, mapping = set(), set(), {}
        for _, i, j in pairs:
            if i not in used_i and j not in used_j:
                used_i.add(i)
                used_j.add(j)
                mapping[j] = i
        return mapping
    if longer is prev:
        return {i: k for i, k in enumerate(best)}
    return {k: i for i, k in enumerate(best)}


def _follow(temps, roots, branch_ids, problem, order, start: str):
    """Quasi-static path over ``order`` (indices into temps); returns (lam per T, jumps)."""
    lam_path = np.full(len(temps), np.nan)
    jumps = []
    current_branch, current_lam, current_t = None, None, None
    for k in order:
        stable = [(r.lam, b) for r, b in zip(roots[k], branch_ids[k], strict=True) if r.stable]
        if not stable:
            current_branch = None
            continue
        chosen = None
        if current_branch is not None:
            for lam, b in stable:
                if b == current_branch:
                    chosen = (lam, b)
        if chosen is None and current_branch is None:
            chosen = stable[0] if start == "collapsed" else stable[-1]
        elif chosen is None:
            # the followed branch ended (fold): relax in the direction of -sigma
            sigma = float(problem.residual(np.asarray(current_lam), temps[k]))
            if sigma < 0:
                candidates = [s for s in stable if s[0] > current_lam] or stable
                chosen = min(candidates, key=lambda s: abs(s[0] - current_lam))
            else:
                candidates = [s for s in stable if s[0] < current_lam] or stable
                chosen = min(candidates, key=lambda s: abs(s[0] - current_lam))
            jumps.append(
                Jump(
                    temperature_c=float(temps[k]),
                    previous_temperature_c=float(current_t),
                    lam_from=float(current_lam),
                    lam_to=float(chosen[0]),
                )
            )
        current_lam, current_branch = chosen
        current_t = temps[k]
        lam_path[k] = current_lam
    return lam_path, tuple(jumps)


def swelling_branches(
    material: GelMaterial,
    temperatures,
    *,
    p_u: float | None = None,
    lam_max: float | None = None,
    grid_points: int = DEFAULT_GRID_POINTS,
    chi_shift: float = 0.0,
) -> SwellingBranches:
    """All free-swelling branches over a temperature grid, with the cooling and heating paths.

    The roots at every temperature come from the same scan as :func:`free_swelling_roots`
    (vectorised over the grid: the elastic part does not depend on T). Roots at neighbouring
    temperatures are linked into branches. The cooling path starts on the collapsed (smallest
    stable) root at the highest temperature and follows its branch by continuation; when the
    branch ends at a fold the gel relaxes in the direction of -sigma to the nearest stable root
    (a jump). The heating path starts on the most swollen stable root at the lowest temperature.
    A cooling jump at a lower temperature than the heating jump is a hysteresis loop. Jump
    temperatures are resolved to the grid step.

    Parameters
    ----------
    material : GelMaterial
        The gel.
    temperatures : array_like
        Temperatures in °C (sorted and made unique), at least one.
    p_u : float or None
        Forced constant unfolded fraction in [0, 1]; None = steady state (report eq. 6).
    lam_max : float or None
        Optional cap on the stretch searched.
    grid_points : int
        Points of the bracketing grid.
    chi_shift : float
        Constant added to chi0 (chi_SP Z_ss of steady light, light eq. 2).

    Returns
    -------
    SwellingBranches
    """
    material = _check_material(material)
    temps = _check_temperatures(temperatures)
    p_u = _check_p_u(p_u, material)
    problem = _FreeSwellingProblem(
        material, p_u, lam_max, _check_grid_points(grid_points), chi_shift
    )
    roots = problem.roots(temps)

    branch_ids: list[list[int]] = []
    next_id = 0
    for k, rk in enumerate(roots):
        ids = [-1] * len(rk)
        if k > 0:
            prev = [(r.lam, r.stable) for r in roots[k - 1]]
            cur = [(r.lam, r.stable) for r in rk]
            for j, i in _link(prev, cur).items():
                ids[j] = branch_ids[k - 1][i]
        for j in range(len(ids)):
            if ids[j] < 0:
                ids[j] = next_id
                next_id += 1
        branch_ids.append(ids)

    order = np.arange(len(temps))
    cooling, cooling_jumps = _follow(temps, roots, branch_ids, problem, order[::-1], "collapsed")
    heating, heating_jumps = _follow(temps, roots, branch_ids, problem, order, "swollen")

    counts = [len(r) for r in roots]
    root_t = np.repeat(temps, counts)
    root_lam = np.array([r.lam for rk in roots for r in rk], dtype=float)
    root_stable = np.array([r.stable for rk in roots for r in rk], dtype=bool)
    root_branch = np.array([b for ids in branch_ids for b in ids], dtype=int)
    for array in (temps, root_t, root_lam, root_stable, root_branch, cooling, heating):
        array.flags.writeable = False
    return SwellingBranches(
        material=material,
        temperatures=temps,
        root_temperature=root_t,
        root_lam=root_lam,
        root_stable=root_stable,
        root_branch=root_branch,
        cooling_lam=cooling,
        heating_lam=heating,
        cooling_jumps=cooling_jumps,
        heating_jumps=heating_jumps,
        p_u=p_u,
        chi_shift=problem.chi_shift,
    )


# ---------------------------------------------------------------------------------------------
# laterally constrained swelling (docs/model.md §9.2)


def constrained_swelling_roots(
    material: GelMaterial,
    temperature_c: float,
    *,
    lateral_stretch: float = 1.0,
    p_u: float | None = None,
    lam_max: float | None = None,
    grid_points: int = DEFAULT_GRID_POINTS,
) -> tuple[SwellingRoot, ...]:
    """Equilibria of a gel bonded to a rigid substrate: lam_x = lam_y = lam_s fixed, sigma_zz = 0.

        c0 (phi/phi0) lam_z^2 zeta_eff - c0 zeta0_eff phi/(2 phi0) - pi_FH(phi) = 0,
        phi = phi0/(lam_s^2 lam_z),  lam_bar^2 = (2 lam_s^2 + lam_z^2)/3      (docs/model.md §9.2)

    Stable roots have d sigma_zz/d lam_z > 0. The lateral stress that holds the gel is
    :func:`constrained_lateral_stress`.

    Parameters
    ----------
    material : GelMaterial
        The gel.
    temperature_c : float
        Temperature in °C.
    lateral_stretch : float
        lam_s, the in-plane stretch imposed by the substrate relative to the as-prepared state.
    p_u : float or None
        Forced unfolded fraction; None = steady state.
    lam_max : float or None
        Optional cap on lam_z.
    grid_points : int
        Points of the bracketing grid.

    Returns
    -------
    tuple of SwellingRoot
        ``lam`` is lam_z, in increasing order.
    """
    material, t, p_u = _check_inputs(material, temperature_c, p_u)
    points = _check_grid_points(grid_points)
    lam_s = _check_number(lateral_stretch, "lateral_stretch")
    if not (math.isfinite(lam_s) and lam_s > 0):
        raise GelbotsInputError(f"lateral_stretch = {lateral_stretch!r} must be > 0")
    phi0 = material.phi0
    lo = phi0 / (PHI_MAX * lam_s**2)
    limit = strand_extension_limit(material)
    if math.isinf(limit):
        hi = phi0 / (PHI_MIN_GAUSSIAN * lam_s**2)
    else:
        room = 3.0 * (limit * (1.0 - LIMIT_MARGIN)) ** 2 - 2.0 * lam_s**2
        if room <= lo * lo:
            raise GelbotsInputError(
                f"lateral_stretch = {lam_s!r} leaves no room below the strands' full extension"
            )
        hi = math.sqrt(room)
    if lam_max is not None:
        hi = min(hi, float(lam_max))
        if not hi > lo:
            raise GelbotsInputError(f"lam_max = {lam_max!r} must exceed lam_z_min = {lo:.4g}")
    grid = _log_grid(lo, hi, points, math.isfinite(limit))
    grid = grid[grid < hi]

    def stretches(lam_z):
        lam_z = np.asarray(lam_z, dtype=float)
        s = np.full(lam_z.shape, lam_s)
        return np.stack([s, s, lam_z], axis=-1)

    def sigma_zz(lam_z):
        with np.errstate(all="ignore"):
            return principal_stress(stretches(lam_z), material, t, p_u)[..., 2]

    def scale(x):
        phi = phi0 / (lam_s**2 * x)
        return 2.0 * np.abs(osmotic_pressure(phi, t, material.chi1)) + material.c0 * phi / phi0

    values = sigma_zz(grid)[None, :]
    _, x, stable, slope = _refine(sigma_zz, scale, grid, values, ())
    return tuple(
        SwellingRoot(
            lam=float(xr), phi=float(phi0 / (lam_s**2 * xr)), stable=bool(st), slope=float(sl)
        )
        for xr, st, sl in zip(x, stable, slope, strict=True)
    )


def constrained_lateral_stress(
    material: GelMaterial,
    temperature_c: float,
    lam_z: float,
    *,
    lateral_stretch: float = 1.0,
    p_u: float | None = None,
) -> float:
    """In-plane stress sigma_xx = c0 (phi/phi0)(lam_s^2 - lam_z^2) zeta_eff at a constrained root.

    Parameters
    ----------
    material : GelMaterial
        The gel.
    temperature_c : float
        Temperature in °C.
    lam_z : float
        Free stretch of a root of :func:`constrained_swelling_roots`.
    lateral_stretch : float
        lam_s.
    p_u : float or None
        Forced unfolded fraction; None = steady state.

    Returns
    -------
    float
        sigma_xx - sigma_zz in kT/v0 (equal to sigma_xx at a root); negative (compressive) when
        lam_z > lam_s.
    """
    lam = np.array([lateral_stretch, lateral_stretch, lam_z], dtype=float)
    sigma = principal_stress(lam, material, temperature_c, p_u)
    return float(sigma[0] - sigma[2])


# ---------------------------------------------------------------------------------------------
# uniaxial stress (docs/model.md §9.3)


def _uniaxial_residual(log_lam, material, t, stress, p_u):
    lam_x, lam_p = np.exp(log_lam)
    sigma = principal_stress(np.array([lam_x, lam_p, lam_p]), material, t, p_u)
    return np.array([sigma[0] - stress, sigma[1]])


def uniaxial_stress_state(
    material: GelMaterial,
    temperature_c: float,
    stress: float,
    *,
    branch: Literal["swollen", "collapsed"] = "swollen",
    p_u: float | None = None,
    max_step: float | None = None,
) -> UniaxialState:
    """Equilibrium under a uniaxial true (Cauchy) stress s along x, lateral faces free.

        sigma_xx = c0 (phi/phi0) zeta_eff lam_x^2 - P = s,
        sigma_yy = sigma_zz = c0 (phi/phi0) zeta_eff lam_perp^2 - P = 0,
        phi = phi0/(lam_x lam_perp^2)                                        (docs/model.md §9.3)

    Solved by continuation in s from the stable free-swelling root on ``branch`` (s = 0), with a
    Newton solve (finite-difference Jacobian, log stretches) at each step.

    Parameters
    ----------
    material : GelMaterial
        The gel.
    temperature_c : float
        Temperature in °C.
    stress : float
        s in kT/v0; s > 0 stretches the gel along x.
    branch : {"swollen", "collapsed"}
        Free-swelling root to start from when several are stable.
    p_u : float or None
        Forced unfolded fraction; None = steady state.
    max_step : float or None
        Largest stress increment of the continuation; default 0.05 c0.

    Returns
    -------
    UniaxialState

    Raises
    ------
    SimulationError
        If the followed branch ends before s is reached (the gel jumps under load).
    """
    material, t, p_u = _check_inputs(material, temperature_c, p_u)
    s_target = _check_number(stress, "stress", " (kT/v0)")
    if not math.isfinite(s_target):
        raise GelbotsInputError(f"stress = {stress!r} must be finite")
    lam0 = free_swelling_stretch(material, t, branch=branch, p_u=p_u)
    step = 0.05 * material.c0 if max_step is None else float(max_step)
    if not step > 0:
        raise GelbotsInputError(f"max_step = {max_step!r} must be > 0")
    n_steps = max(1, math.ceil(abs(s_target) / step))
    x = np.log(np.array([lam0, lam0]))
    scale = 1.0 / material.c0
    for s in np.linspace(0.0, s_target, n_steps + 1)[1:]:
        x = _newton(lambda v, s=s: scale * _uniaxial_residual(v, material, t, s, p_u), x)
    residual = float(np.max(np.abs(_uniaxial_residual(x, material, t, s_target, p_u))))
    if not residual <= 1e-10 * max(1.0, abs(s_target) / material.c0):
        raise SimulationError(
            f"uniaxial equilibrium at stress = {s_target!r} not found (residual {residual:.3g}); "
            "the branch may end under this load"
        )
    lam_x, lam_p = np.exp(x)
    return UniaxialState(
        lam_axial=float(lam_x),
        lam_lateral=float(lam_p),
        phi=float(material.phi0 / (lam_x * lam_p * lam_p)),
        residual=residual,
    )


def _newton(func, x0, tol=1e-14, max_iter=50):
    """Damped Newton with a finite-difference Jacobian for a small system."""
    x = np.array(x0, dtype=float)
    f = func(x)
    for _ in range(max_iter):
        if np.max(np.abs(f)) < tol:
            break
        jac = np.empty((f.size, x.size))
        for i in range(x.size):
            h = 1e-7 * max(1.0, abs(x[i]))
            dx = np.zeros_like(x)
            dx[i] = h
            jac[:, i] = (func(x + dx) - func(x - dx)) / (2 * h)
        try:
            delta = np.linalg.solve(jac, -f)
        except np.linalg.LinAlgError:
            break
        alpha = 1.0
        while alpha > 1e-4:
            trial = x + alpha * delta
            with np.errstate(all="ignore"):
                ft = func(trial)
            if np.all(np.isfinite(ft)) and np.max(np.abs(ft)) < np.max(np.abs(f)):
                break
            alpha *= 0.5
        else:
            break
        x, f = trial, ft
    return x


__all__ = [
    "DEFAULT_GRID_POINTS",
    "Jump",
    "SwellingBranches",
    "SwellingRoot",
    "UniaxialState",
    "constrained_lateral_stress",
    "constrained_swelling_roots",
    "free_swelling_bounds",
    "free_swelling_roots",
    "free_swelling_stretch",
    "swelling_branches",
    "uniaxial_stress_state",
]
