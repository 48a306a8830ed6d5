"""Homogeneous equilibria: free swelling (docs/model.md §3, §9.1), loops (§6.8), §9.2, §9.3."""

import math
import sys

import numpy as np
import pytest
from scipy.optimize import brentq

from gelbots.equilibrium import (
    constrained_lateral_stress,
    constrained_swelling_roots,
    free_swelling_bounds,
    free_swelling_roots,
    free_swelling_stretch,
    swelling_branches,
    uniaxial_stress_state,
)
from gelbots.errors import GelbotsInputError
from gelbots.physics.flory_huggins import osmotic_pressure_derivative
from gelbots.physics.material import GelMaterial
from gelbots.physics.stress import energy_density, free_swelling_residual, principal_stress

NEO = GelMaterial(phi0=0.1, c0=1e-3, n=math.inf)
FJC4 = GelMaterial(phi0=0.1, c0=1e-3, n=4)
LOOP = GelMaterial(phi0=0.3, c0=5e-4, n=4, l=4, gamma_over_b=1.0, kappa=1e4)
LITERAL = LOOP.with_(strand_model="report-literal")


def single_root(material, t, **kw):
    roots = free_swelling_roots(material, t, **kw)
    assert len(roots) == 1, roots
    assert roots[0].stable
    return roots[0].lam


# ---------------------------------------------------------------------------------------------
# docs/model.md §3 free-swelling table and §9.1


@pytest.mark.parametrize(
    ("material", "t", "lam"),
    [
        (NEO, 15, 1.2497),
        (NEO, 20, 1.1875),
        (NEO, 30, 0.9839),
        (FJC4, 15, 1.1824),
        (FJC4, 20, 1.1321),
        (FJC4, 30, 0.9617),
    ],
)
def test_free_swelling_four_digits(material, t, lam):
    assert single_root(material, t) == pytest.approx(lam, abs=1e-4)


TABLE = [  # docs/model.md §3, "Free swelling lambda" table, three decimals
    (NEO, {15: 1.250, 20: 1.188, 25: 1.108, 30: 0.984, 40: 0.570}),
    (FJC4, {15: 1.182, 20: 1.132, 25: 1.066, 30: 0.962, 35: 0.637}),
    (
        GelMaterial(phi0=0.139, c0=1.3e-3, n=math.inf),
        {15: 1.336, 20: 1.267, 25: 1.177, 30: 1.033, 40: 0.635},
    ),
    (GelMaterial(phi0=0.25, c0=1e-3, n=4), {15: 1.521, 20: 1.461, 25: 1.375, 30: 1.219}),
]


@pytest.mark.parametrize(("material", "row"), TABLE)
def test_free_swelling_table_rows(material, row):
    for t, lam in row.items():
        assert single_root(material, t) == pytest.approx(lam, abs=5e-4), t


def test_infinite_n_equals_neo_hookean_and_phi_of_section_2_5():
    # docs/model.md §2.5 table: phi_eq = 0.0512 (15 °C), 0.1050 (30 °C)
    assert free_swelling_roots(NEO, 15)[0].phi == pytest.approx(0.0512, abs=5e-5)
    assert free_swelling_roots(NEO, 30)[0].phi == pytest.approx(0.1050, abs=5e-5)
    big = NEO.with_(n=1e9)
    assert single_root(big, 20) == pytest.approx(single_root(NEO, 20), abs=1e-8)


def test_discontinuous_transition_window_and_maxwell_temperature():
    # docs/model.md §3: phi0 = 0.1, c0 = 1e-4: three roots in 33.5-34.2 °C, T_VPT = 33.8 °C by the
    # global free-energy minimum, phi 0.063 -> 0.322
    m = NEO.with_(c0=1e-4)
    assert len(free_swelling_roots(m, 33.4)) == 1
    assert len(free_swelling_roots(m, 33.6)) == 3
    assert len(free_swelling_roots(m, 34.1)) == 3
    assert len(free_swelling_roots(m, 34.3)) == 1

    def energy(lam, t):
        return float(energy_density(np.array([lam, lam, lam]), m, t))

    def gap(t):
        roots = [r for r in free_swelling_roots(m, t) if r.stable]
        return energy(roots[-1].lam, t) - energy(roots[0].lam, t)  # swollen - collapsed

    t_vpt = brentq(gap, 33.6, 34.1, xtol=1e-4)
    assert t_vpt == pytest.approx(33.8, abs=0.05)
    stable = [r for r in free_swelling_roots(m, t_vpt) if r.stable]
    # (phi of the coexisting states is steep in T: docs/model.md's third digit is matched to +-2e-3)
    assert stable[-1].phi == pytest.approx(0.063, abs=5e-4)
    assert stable[0].phi == pytest.approx(0.322, abs=2e-3)


def test_stability_sign_convention():
    # Independent checks of "stable <=> d sigma/d lam > 0": (i) the energy F(lam) = W(lam,lam,lam)
    # has a minimum at stable roots and a maximum at the unstable one; (ii) the relaxational
    # dynamics d lam/dt = -sigma (tension shrinks the gel) runs away from the unstable root.
    m = NEO.with_(c0=1e-4)
    roots = free_swelling_roots(m, 34.0)
    assert [r.stable for r in roots] == [True, False, True]
    for r in roots:
        h = 1e-3 * r.lam
        f = [float(energy_density(np.full(3, r.lam + d), m, 34.0)) for d in (-h, 0.0, h)]
        curvature = (f[0] - 2 * f[1] + f[2]) / h**2
        assert (curvature > 0) == r.stable
        assert (r.slope > 0) == r.stable
    mid = roots[1].lam
    for start, target in ((mid * 0.999, roots[0].lam), (mid * 1.001, roots[2].lam)):
        lam = start
        for _ in range(4000):
            lam -= 50.0 * float(free_swelling_residual(lam, m, 34.0))
        assert lam == pytest.approx(target, rel=1e-3)


# ---------------------------------------------------------------------------------------------
# loops (docs/model.md §6.8)


@pytest.mark.parametrize(("l", "lam"), [(0, 1.713), (2, 1.863), (4, 1.936)])
def test_report_literal_loop_curves(l, lam):
    assert single_root(LITERAL.with_(l=l), 15) == pytest.approx(lam, abs=5e-4)


def test_report_literal_loops_add_swelling_only_on_cooling():
    # docs/model.md §6.8: lam(30 °C) = 1.433-1.451 for l = 0..8
    values = [single_root(LITERAL.with_(l=l), 30) for l in (0, 2, 4, 8)]
    assert min(values) == pytest.approx(1.433, abs=5e-4)
    assert max(values) == pytest.approx(1.451, abs=5e-4)


def test_report_literal_l8_is_the_unfolded_strand_root():
    # At lam >= 1.95 every strand is unfolded (1 - p_U underflows to 0), so the l = 8 root is
    # the root of the loop-free FJC with n + l = 12 segments.
    loops = single_root(LITERAL.with_(l=8), 15)
    assert loops == pytest.approx(single_root(LITERAL.with_(n=12, l=0), 15), abs=1e-10)


def test_shared_end_to_end_loop_numbers():
    # docs/model.md §6.8, variant B: lam(15 °C) = 2.34 (l = 4), 3.04 (l = 16); roots 1.45/1.71/1.87 at 30 °C
    assert single_root(LOOP, 15) == pytest.approx(2.34, abs=5e-3)
    assert single_root(LOOP.with_(l=16), 15) == pytest.approx(3.04, abs=5e-3)
    roots = free_swelling_roots(LOOP, 30)
    assert [round(r.lam, 2) for r in roots] == [1.45, 1.71, 1.87]
    assert [r.stable for r in roots] == [True, False, True]
    for r in roots:
        assert abs(float(free_swelling_residual(r.lam, LOOP, 30))) < 1e-12


@pytest.mark.parametrize("model", ["report-literal", "shared-end-to-end"])
def test_forced_p_u_reduces_to_strand_curves(model):
    m = LOOP.with_(strand_model=model)
    folded = m.with_(l=0)
    for t in (15, 25, 33):
        assert single_root(m, t, p_u=0.0) == pytest.approx(single_root(folded, t), abs=1e-12)
    if model == "report-literal":
        unfolded = m.with_(n=8, l=0)
        for t in (15, 25, 33):
            assert single_root(m, t, p_u=1.0) == pytest.approx(single_root(unfolded, t), abs=1e-12)


def test_loop_curves_lie_between_the_strand_curves():
    temps = np.arange(10, 40.1, 2.5)
    for m in (LITERAL, LOOP):
        low = swelling_branches(m, temps, p_u=0.0)
        high = swelling_branches(m, temps, p_u=1.0)
        loops = swelling_branches(m, temps)
        for t in temps:
            lo, hi = low.roots_at(t), high.roots_at(t)
            assert lo.size == 1 and hi.size == 1
            roots = loops.roots_at(t)
            assert roots.size in (1, 3)
            # sigma is linear in p_U at fixed lam, so every root lies between the two curves.
            # (Report-literal below lam = 2^(-1/4): the zeta0 term makes unfolded strands
            # slightly stiffer, so the n + l curve is then the lower one.)
            bounds = sorted((lo[0], hi[0]))
            assert np.all(roots >= bounds[0] - 1e-12) and np.all(roots <= bounds[1] + 1e-12)
    # report-literal with p_U = 1 is exactly the l = 0 curve of n + l segments
    unfolded = swelling_branches(LITERAL.with_(n=8, l=0), temps)
    np.testing.assert_allclose(
        swelling_branches(LITERAL, temps, p_u=1.0).root_lam, unfolded.root_lam, rtol=1e-12
    )


def test_branches_and_hysteresis_shared_end_to_end():
    temps = np.arange(5, 40.01, 0.5)
    b = swelling_branches(LOOP, temps)
    assert b.n_branches == 3
    # roots at each T alternate stable/unstable/stable; each branch has one stability
    for t in temps:
        stab = b.root_stable[b.root_temperature == t]
        assert list(stab) in ([True], [True, False, True])
    for k in range(b.n_branches):
        _, lam, _ = b.branch(k)
        assert lam.size > 0 and np.all(np.isfinite(lam))
    # every path point is a stable root
    for path in (b.cooling_lam, b.heating_lam):
        for t, lam in zip(temps, path, strict=True):
            mask = (b.root_temperature == t) & b.root_stable
            assert np.min(np.abs(b.root_lam[mask] - lam)) == 0.0
    assert len(b.cooling_jumps) == 1 and len(b.heating_jumps) == 1
    cool, heat = b.cooling_jumps[0], b.heating_jumps[0]
    assert cool.lam_to > cool.lam_from and heat.lam_to < heat.lam_from
    assert cool.temperature_c < heat.temperature_c  # hysteresis loop
    assert cool.temperature_c < 30 < heat.temperature_c  # three roots at 30 °C (docs/model.md §6.8)
    # the swollen state at 15 °C on cooling, the collapsed state at 40 °C on heating
    assert b.cooling_lam[temps == 15][0] == pytest.approx(2.34, abs=5e-3)
    assert b.heating_lam[-1] == b.cooling_lam[-1]
    assert np.all(b.heating_lam >= b.cooling_lam - 1e-12)


def test_no_jumps_for_report_literal_and_continuous_neo_hookean():
    temps = np.arange(5, 40.01, 1.0)
    for m in (LITERAL, LITERAL.with_(l=16), NEO):
        b = swelling_branches(m, temps)
        assert b.n_branches == 1 and not b.cooling_jumps and not b.heating_jumps
        np.testing.assert_array_equal(b.cooling_lam, b.heating_lam)


def test_roots_are_verified_near_the_extension_limit():
    # long loops swell close to full extension of the unfolded strand: the scan must stay finite
    for m in (
        LOOP.with_(l=16),
        LOOP.with_(l=16, kappa=1e6, gamma_over_b=2.0),
        FJC4.with_(phi0=0.6, c0=1e-4),
    ):
        lo, hi = free_swelling_bounds(m)
        for t in (5, 15, 30, 40):
            roots = free_swelling_roots(m, t)
            assert len(roots) % 2 == 1
            for r in roots:
                assert lo < r.lam < hi
                assert abs(float(free_swelling_residual(r.lam, m, t))) < 1e-10


def test_free_swelling_stretch_branch_choice():
    assert free_swelling_stretch(LOOP, 30) == pytest.approx(1.874, abs=1e-3)
    assert free_swelling_stretch(LOOP, 30, branch="collapsed") == pytest.approx(1.452, abs=1e-3)


# ---------------------------------------------------------------------------------------------
# docs/model.md §9.2: gel bonded to a rigid substrate


@pytest.mark.parametrize(("t", "lam_z"), [(15, 1.3995), (20, 1.2892), (30, 0.9792)])
def test_laterally_constrained_neo_hookean(t, lam_z):
    roots = constrained_swelling_roots(NEO, t, lateral_stretch=1.0)
    assert len(roots) == 1 and roots[0].stable
    assert roots[0].lam == pytest.approx(lam_z, abs=1e-4)
    sxx = constrained_lateral_stress(NEO, t, roots[0].lam)
    assert (sxx < 0) == (roots[0].lam > 1.0)  # compressive when lam_z > lam_s


def test_laterally_constrained_consistency_with_loops():
    # lam_s equal to the free-swelling stretch: the free state is a constrained root
    for m in (FJC4, LOOP):
        lam0 = free_swelling_stretch(m, 20)
        roots = constrained_swelling_roots(m, 20, lateral_stretch=lam0)
        assert any(abs(r.lam - lam0) < 1e-9 for r in roots)
    # with loops and lam_s = 1.5, sigma_zz = 0 at every root (docs/model.md §9.2 with eq. 11)
    for r in constrained_swelling_roots(LOOP, 15, lateral_stretch=1.5):
        s = principal_stress(np.array([1.5, 1.5, r.lam]), LOOP, 15)
        assert abs(s[2]) < 1e-12


# ---------------------------------------------------------------------------------------------
# docs/model.md §9.3: uniaxial stress


def test_uniaxial_zero_stress_is_free_swelling():
    for m in (NEO, FJC4, LOOP):
        state = uniaxial_stress_state(m, 20, 0.0)
        lam0 = free_swelling_stretch(m, 20)
        assert state.lam_axial == pytest.approx(lam0, abs=1e-12)
        assert state.lam_lateral == pytest.approx(lam0, abs=1e-12)


def test_uniaxial_linear_response_neo_hookean():
    # small s: lam_x - lam_perp = s lam0/(2G) and (lam_x - lam0)/lam0 = s/E with
    # G = c0 (phi/phi0)^(1/3), K = phi dP/dphi - G/3, E = 9KG/(3K + G) (docs/model.md §2.5)
    t = 20.0
    lam0 = free_swelling_stretch(NEO, t)
    phi = NEO.phi0 / lam0**3
    g = NEO.c0 * (phi / NEO.phi0) ** (1 / 3)
    k = phi * (float(osmotic_pressure_derivative(phi, t)) + NEO.c0 / (2 * NEO.phi0)) - g / 3
    assert g == pytest.approx(8.4e-4, rel=0.01) and k == pytest.approx(1.07e-3, rel=0.01)
    e = 9 * k * g / (3 * k + g)
    s = 1e-3 * g
    state = uniaxial_stress_state(NEO, t, s)
    assert state.lam_axial - state.lam_lateral == pytest.approx(s * lam0 / (2 * g), rel=2e-3)
    assert (state.lam_axial - lam0) / lam0 == pytest.approx(s / e, rel=2e-3)


@pytest.mark.parametrize("material", [FJC4, LOOP, LITERAL])
def test_uniaxial_balance_equations(material):
    for s in (2e-4, -1e-4):
        st = uniaxial_stress_state(material, 20, s)
        sig = principal_stress(
            np.array([st.lam_axial, st.lam_lateral, st.lam_lateral]), material, 20
        )
        assert abs(sig[0] - s) < 1e-10 and abs(sig[1]) < 1e-10 and abs(sig[2]) < 1e-10
        assert (st.lam_axial > st.lam_lateral) == (s > 0)


# ---------------------------------------------------------------------------------------------
# input validation


@pytest.mark.parametrize(
    ("call", "name"),
    [
        (lambda: swelling_branches(NEO, []), "temperatures"),
        (lambda: swelling_branches(NEO, [15, float("nan")]), "temperatures"),
        (lambda: free_swelling_roots(NEO, "warm"), "temperature_c"),
        (lambda: free_swelling_roots(LOOP, 15, p_u=1.5), "p_u"),
        (lambda: free_swelling_roots(NEO, 15, lam_max=0.1), "lam_max"),
        (lambda: free_swelling_roots(NEO, 15, grid_points=3), "grid_points"),
        (lambda: free_swelling_roots("gel", 15), "material"),
        (lambda: constrained_swelling_roots(NEO, 15, lateral_stretch=-1), "lateral_stretch"),
        (lambda: uniaxial_stress_state(NEO, 15, float("inf")), "stress"),
        (lambda: free_swelling_stretch(NEO, 15, branch="middle"), "branch"),
    ],
)
def test_bad_input_names_the_parameter(call, name):
    with pytest.raises(GelbotsInputError, match=name):
        call()


def test_brentq_fallback_gives_the_same_roots(monkeypatch):
    # scipy < 1.15 has no scipy.optimize.elementwise: the per-bracket brentq path is used
    fast = free_swelling_roots(LOOP, 30)
    monkeypatch.setitem(sys.modules, "scipy.optimize.elementwise", None)
    slow = free_swelling_roots(LOOP, 30)
    assert [r.stable for r in slow] == [r.stable for r in fast]
    np.testing.assert_allclose([r.lam for r in slow], [r.lam for r in fast], rtol=1e-12)
