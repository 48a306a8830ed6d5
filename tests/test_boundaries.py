"""Boundary conditions in scenario files: clamps, walls, tractions and forces on gel faces
(docs/model.md §5, §9.2, §9.3), the same worlds as the Python API, and one error line each."""

from __future__ import annotations

import math
from pathlib import Path

import jax
import numpy as np
import pytest
from test_config import assert_file_refused, write

from gelbots import lattice, scenario_run
from gelbots.equilibrium import uniaxial_stress_state
from gelbots.physics.material import GelMaterial
from gelbots.scenarios import registry

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
NEO = GelMaterial(phi0=0.1, c0=1e-3, n=math.inf)
FAST = ["outputs.figures=false", "outputs.series_every=1000", "outputs.checkpoint_every=1000"]

SLAB = """
[materials.gel]
phi0 = 0.1
n = "gaussian"
[[gels]]
name = "slab"
size = [3, 2, 2]
material = "gel"
[protocol]
[[protocol.steps]]
temperature = 20
duration = 10
"""


def _leaves_equal(a, b) -> None:
    leaves_a, tree_a = jax.tree_util.tree_flatten(a)
    leaves_b, tree_b = jax.tree_util.tree_flatten(b)
    assert tree_a == tree_b
    for x, y in zip(leaves_a, leaves_b, strict=True):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


@pytest.mark.slow
def test_clamped_slab_file_builds_the_python_world_and_reaches_the_constrained_stretch(tmp_path):
    """docs/model.md §9.2 from examples/clamped_slab.toml: bottom clamped, frictionless side
    walls, lambda_z = 1.3995 at 15 °C."""
    cfg = registry.load_scenario(EXAMPLES / "clamped_slab.toml", FAST)
    built = registry.build(cfg)
    python = lattice.make_world(lattice.box((3, 3, 2), NEO, name="slab", region="slab"))
    python = python.clamp(0, "z-")
    for face in ("x-", "x+", "y-", "y+"):
        python = python.frictionless_wall(0, face)
    for part in ("gels", "region_index", "fixed", "region_names"):
        _leaves_equal(getattr(built.world, part), getattr(python, part))
    assert built.world.external_forces is None

    x = np.asarray(scenario_run.run_scenario(cfg, tmp_path / "run").outcome.state.positions[0])
    reference = np.asarray(built.world.gels[0].reference_positions)
    np.testing.assert_array_equal(x[:, :, :, 0], reference[:, :, :, 0])  # clamped bottom
    np.testing.assert_array_equal(x[0, [0, -1]], reference[0, [0, -1]])  # x walls
    np.testing.assert_array_equal(x[1, :, [0, -1]], reference[1, :, [0, -1]])  # y walls
    np.testing.assert_allclose(x[2, :, :, -1] / 2, 1.3995, rtol=1e-4)


def _uniaxial_state(traction: float, temperature: float):
    """Equilibrium under a dead-load traction (force per reference area): the Cauchy stress
    is traction / lam_perp^2 (docs/model.md §9.3), solved by fixed-point iteration."""
    stress = traction
    for _ in range(50):
        state = uniaxial_stress_state(NEO, temperature, stress)
        stress = traction / state.lam_lateral**2
    return state


@pytest.mark.slow
def test_traction_on_a_bar_gives_the_uniaxial_equilibrium(tmp_path):
    """examples/pulled_bar.toml: t = 2e-4 kT/v0 on the x faces; the bar reaches the
    homogeneous uniaxial equilibrium of docs/model.md §9.3 (lateral faces free)."""
    cfg = registry.load_scenario(EXAMPLES / "pulled_bar.toml", FAST)
    result = scenario_run.run_scenario(cfg, tmp_path / "run")
    x = np.asarray(result.outcome.state.positions[0])
    lam = [
        (np.take(x[a], -1, axis=a).mean() - np.take(x[a], 0, axis=a).mean()) / n
        for a, n in enumerate((4, 2, 2))
    ]
    expected = _uniaxial_state(2e-4, 20.0)
    free = uniaxial_stress_state(NEO, 20.0, 0.0).lam_axial
    assert expected.lam_axial > free * 1.05 and expected.lam_lateral < free
    np.testing.assert_allclose(lam[0], expected.lam_axial, rtol=1e-6)
    np.testing.assert_allclose(lam[1:], expected.lam_lateral, rtol=1e-6)


@pytest.mark.parametrize("face", lattice.FACES)
@pytest.mark.slow
def test_traction_and_force_sum_to_the_face_load(tmp_path, face):
    """Sum of the nodal external forces = traction x reference area, or the given force."""
    text = SLAB + (
        f'[[boundaries]]\nkind = "traction"\nfaces = ["{face}"]\ntraction = [1e-4, -2e-4, 3e-4]\n'
    )
    world = registry.build(registry.load_scenario(write(tmp_path, text))).world
    area = {"x": 2 * 2, "y": 3 * 2, "z": 3 * 2}[face[0]]
    total = np.sum(np.asarray(world.external_forces[0]), axis=(1, 2, 3))
    np.testing.assert_allclose(total, np.array([1e-4, -2e-4, 3e-4]) * area, rtol=1e-12)
    loaded = np.any(np.asarray(world.external_forces[0]) != 0, axis=0)
    np.testing.assert_array_equal(loaded, lattice.face_nodes(world.gels[0], face))

    text = SLAB + f'[[boundaries]]\nkind = "force"\nfaces = ["{face}"]\nforce = [0, 0, -1e-3]\n'
    world = registry.build(registry.load_scenario(write(tmp_path, text))).world
    total = np.sum(np.asarray(world.external_forces[0]), axis=(1, 2, 3))
    np.testing.assert_allclose(total, [0.0, 0.0, -1e-3], rtol=1e-12, atol=1e-18)


def test_face_area_weights_of_a_blocks_gel_are_tributary_areas():
    """An L-shaped gel: the x- face nodes carry a quarter of every element side they touch."""
    parts = [
        lattice.Block((1, 2, 1), (0, 0, 0), NEO, "a"),
        lattice.Block((1, 1, 1), (0, 0, 1), NEO, "a"),
    ]
    weights = lattice.face_area_weights(lattice.blocks(parts), "x-")[0]
    np.testing.assert_allclose(weights, [[0.25, 0.5, 0.25], [0.5, 0.75, 0.25], [0.25, 0.25, 0.0]])


TWO_GELS = (
    SLAB + '[[gels]]\nname = "other"\nsize = [1, 1, 1]\nmaterial = "gel"\norigin = [5, 0, 0]\n'
)

# (case, file text, words the error line must contain): checked by both validate and run
BAD_BOUNDARIES = [
    (
        "unknown kind",
        SLAB + '[[boundaries]]\nkind = "glue"\nfaces = ["x-"]\n',
        ["boundaries.0.kind", "'clamp', 'wall', 'traction', 'force'", "glue"],
    ),
    (
        "missing kind",
        SLAB + '[[boundaries]]\nfaces = ["x-"]\n',
        ["boundaries.0.kind", "must be one of 'clamp'"],
    ),
    (
        "unknown face",
        SLAB + '[[boundaries]]\nkind = "clamp"\nfaces = ["w+"]\n',
        ["boundaries.0.faces.0", "'x-'", "'w+'"],
    ),
    (
        "no faces",
        SLAB + '[[boundaries]]\nkind = "wall"\nfaces = []\n',
        ["boundaries.0.faces", "at least 1"],
    ),
    (
        "missing faces",
        SLAB + '[[boundaries]]\nkind = "wall"\n',
        ["boundaries.0.faces", "Field required"],
    ),
    (
        "face twice",
        SLAB + '[[boundaries]]\nkind = "wall"\nfaces = ["x-", "x-"]\n',
        ["boundaries.0", "names a face twice"],
    ),
    (
        "unknown gel",
        SLAB + '[[boundaries]]\nkind = "clamp"\ngel = "slap"\nfaces = ["x-"]\n',
        ["boundaries.0.gel", "unknown gel 'slap'", "'slab'"],
    ),
    (
        "gel not named with two gels",
        TWO_GELS + '[[boundaries]]\nkind = "clamp"\nfaces = ["x-"]\n',
        ["boundaries.0.gel", "give the gel", "'other'"],
    ),
    (
        "short traction",
        SLAB + '[[boundaries]]\nkind = "traction"\nfaces = ["x+"]\ntraction = [1e-4, 0]\n',
        ["boundaries.0.traction", "at least 3"],
    ),
    (
        "infinite traction",
        SLAB + '[[boundaries]]\nkind = "traction"\nfaces = ["x+"]\ntraction = [inf, 0, 0]\n',
        ["boundaries.0.traction.0", "finite number"],
    ),
    (
        "missing traction",
        SLAB + '[[boundaries]]\nkind = "traction"\nfaces = ["x+"]\n',
        ["boundaries.0.traction", "Field required"],
    ),
    (
        "text force",
        SLAB + '[[boundaries]]\nkind = "force"\nfaces = ["x+"]\nforce = ["up", 0, 0]\n',
        ["boundaries.0.force.0", "valid number"],
    ),
    (
        "traction on a force entry",
        SLAB + '[[boundaries]]\nkind = "force"\nfaces = ["x+"]\ntraction = [1, 0, 0]\n',
        ["boundaries.0", "unknown key 'traction'", "allowed keys"],
    ),
    (
        "load on a clamped face",
        SLAB
        + '[[boundaries]]\nkind = "clamp"\nfaces = ["x-"]\n'
        + '[[boundaries]]\nkind = "force"\nfaces = ["x-"]\nforce = [1, 0, 0]\n',
        ["boundaries.1", "face x- of gel 'slab' is clamped"],
    ),
    (
        "free swelling with boundaries",
        '[scenario]\nkind = "free_swelling"\n'
        + SLAB
        + '[[boundaries]]\nkind = "clamp"\nfaces = ["x-"]\n',
        ["free_swelling", "takes no [[boundaries]]"],
    ),
    (
        "gelbot gel name",
        '[scenario]\nkind = "gelbot"\n[[boundaries]]\nkind = "clamp"\ngel = "bot"\nfaces = ["x-"]\n',
        ["boundaries.0.gel", "unknown gel 'bot'", "'gelbot'"],
    ),
]


@pytest.mark.parametrize("command", ["validate", "run"])
@pytest.mark.parametrize("case, text, words", BAD_BOUNDARIES, ids=[b[0] for b in BAD_BOUNDARIES])
def test_bad_boundaries_are_one_line_exit_2(tmp_path, capsys, command, case, text, words):
    path = write(tmp_path, text)
    assert_file_refused(command, path, tmp_path, capsys, words)
