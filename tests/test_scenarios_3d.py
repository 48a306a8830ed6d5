"""Scenarios free_swelling and pattern: real physics checks on small gels (docs/model.md §9.1, Fig. 1)."""

import pytest

from gelbots.errors import GelbotsInputError
from gelbots.physics.material import GelMaterial
from gelbots.scenarios import free_swelling, pattern


def test_default_materials_follow_the_loop_choice():
    plain = free_swelling.default_material(0.0)
    assert (plain.phi0, plain.c0, plain.n, plain.l) == (0.1, 1e-3, 4.0, 0.0)
    loop = free_swelling.default_material(4.0)
    assert (loop.phi0, loop.c0, loop.n, loop.l, loop.kappa) == (0.2, 1e-3, 4.0, 4.0, 1e3)
    assert free_swelling.default_material(4.0, phi0=0.3, kappa=None).phi0 == 0.3


def test_reachable_equilibrium_follows_the_branch():
    # the Fig. 4 gel (gelbots swelling defaults): at 30 °C roots 1.452 (stable), 1.710
    # (unstable), 1.874 (stable)
    material = GelMaterial(phi0=0.3, c0=5e-4, n=4.0, l=4.0)
    assert free_swelling.reachable_equilibrium(material, 30.0, 1.0) == pytest.approx(1.45, abs=0.01)
    assert free_swelling.reachable_equilibrium(material, 30.0, 2.0) == pytest.approx(1.87, abs=0.01)
    assert free_swelling.reachable_equilibrium(material, 30.0, 1.65) == pytest.approx(
        1.45, abs=0.01
    )
    assert free_swelling.reachable_equilibrium(material, 30.0, 1.75) == pytest.approx(
        1.87, abs=0.01
    )


@pytest.mark.parametrize(
    ("changes", "name"),
    [
        ({"size": 0}, "size"),
        ({"t1_c": 150.0}, "t1_c"),
        ({"phi0": 1.5}, "phi0"),
        ({"t_end": -1.0}, "t_end"),
    ],
)
def test_free_swelling_spec_rejects_bad_values(changes, name):
    with pytest.raises(GelbotsInputError, match=name):
        free_swelling.FreeSwellingSpec(**changes)


def test_free_cube_converges_to_the_equilibrium_root(tmp_path):
    summary = free_swelling.run(free_swelling.FreeSwellingSpec(size=2), tmp_path / "cube")
    assert summary["at_rest"]
    assert summary["lam_equilibrium"] == pytest.approx(1.8370137730893, rel=1e-12)
    assert abs(summary["relative_difference_volume"]) <= 1e-4
    assert abs(summary["relative_difference_edge"]) <= 1e-4
    assert summary["lam_initial"] == pytest.approx(1.174820958629211, rel=1e-12)


@pytest.mark.slow
def test_pattern_loop_sections_swell_more_on_cooling(tmp_path):
    spec = pattern.PatternSpec(sections=4, section_size=(2, 2, 2))
    summary = pattern.run(spec, tmp_path / "pattern")
    assert summary["at_rest"]
    sections = summary["sections"]
    assert [s["loops"] for s in sections] == [False, True, False, True]
    for s in sections:
        assert s["length_change"] > 1.1  # everything swells on cooling below the LCST
        if s["loops"]:
            assert s["final"]["p_u"] > 0.9  # the loops unfold
        else:
            assert s["final"]["p_u"] == 0.0
    assert summary["length_change_loops"] > 1.05 * summary["length_change_plain"]
    assert summary["volume_change_loops"] > 1.2 * summary["volume_change_plain"]
    assert 1.1 < summary["length_ratio_final"] < 1.6
    assert summary["length_ratio_initial"] < summary["length_ratio_final"]


def test_pattern_spec_rejects_bad_values():
    with pytest.raises(GelbotsInputError, match="section_size"):
        pattern.PatternSpec(section_size=(2, 0, 2))
    with pytest.raises(GelbotsInputError, match="loops"):
        pattern.PatternSpec(loops=0.0)
