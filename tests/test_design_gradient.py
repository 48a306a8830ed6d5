"""The forward-mode derivatives of the stride and the speed (gelbots.design.gradient) against
central finite differences, on the small bot (2x2x4 end blocks, 6x2x2 middle, no loops), one
short gait cycle at a fixed time step: the report's six steps, and the two-step gait whose
steps do several events together."""

import jax.numpy as jnp
import numpy as np
import pytest

from gelbots import analysis
from gelbots.design.gradient import centroid_weights, directional, gait_path
from gelbots.scenarios.gelbot import GelBotDesign, bot_gel

SMALL = GelBotDesign(end_size=(2, 2, 4), middle_size=(6, 2, 2), loop_blocks=())


def test_centroid_weights_give_the_centroid_of_the_element_centres():
    gel = bot_gel(SMALL)
    layout = analysis.GelLayout(
        np.asarray(gel.element_mask), np.asarray(gel.region_id), gel.region_names
    )
    positions = np.random.default_rng(3).normal(size=(3, *layout.node_shape))
    weights = centroid_weights(gel.element_mask)
    expected = analysis.bot_centroid(positions, layout)
    assert np.einsum("dijk,ijk->d", positions, weights) == pytest.approx(expected, rel=1e-12)


TWO_STEP_GAIT = ("cool L + heat R + cool M", "cool R + heat L + heat M")


@pytest.mark.slow
@pytest.mark.parametrize(
    ("sequence", "point", "flat"),
    [
        # the report's six steps: durations off the 2 τ0 grid, so smooth in them
        (None, {"cold": 15.0, "time_cool_M": 401.0, "time_heat_L": 151.0}, None),
        # events done together: the step "cool L + heat R + cool M" lasts the longest of its
        # events' durations, so its derivative goes to cool M and none to the shorter heat R
        (TWO_STEP_GAIT, {"time_cool_M": 401.0, "time_heat_R": 151.0}, "time_heat_R"),
    ],
    ids=["six-steps", "merged-steps"],
)
def test_jvp_of_stride_and_speed_matches_central_differences(sequence, point, flat):
    path = gait_path(
        SMALL, {"cool M": 400.0, "heat M": 400.0}, 200.0, cycles=1, dt=2.0, sequence=sequence
    )
    names = list(point)
    steps = {"cold": 1e-4}  # the path has kinks (contacts, landing steps): small steps
    linearized = directional(path, names)
    point = np.array(list(point.values()))
    zero = jnp.zeros(len(names))
    values, _ = linearized(jnp.asarray(point), zero)
    assert values[3] == 0.0 and values[0] > 0.1  # no failure; the bot walks forwards
    for k, name in enumerate(names):
        _, derivative = linearized(jnp.asarray(point), zero.at[k].set(1.0))
        shift = np.zeros(len(names))
        shift[k] = steps.get(name, 1e-2)
        plus, _ = linearized(jnp.asarray(point + shift), zero)
        minus, _ = linearized(jnp.asarray(point - shift), zero)
        central = (np.asarray(plus[:2]) - np.asarray(minus[:2])) / (2 * shift[k])
        if name == flat:  # a shorter event of a joined step: no effect at all
            assert np.all(np.asarray(derivative) == 0.0) and np.all(central == 0.0)
            continue
        assert np.asarray(derivative) == pytest.approx(central, rel=1e-3), name
        assert abs(central[0]) > 1e-5  # a derivative that can fail the check


@pytest.mark.slow
def test_refinement_climbs_on_the_path_and_writes_a_runnable_scenario(tmp_path):
    import pandas as pd

    from gelbots.design.refine import refine
    from gelbots.design.spec import load_design
    from gelbots.scenarios import registry
    from tests.test_config import write
    from tests.test_design import TINY_BASE

    spec = write(
        tmp_path,
        'objective = "speed"\n' + TINY_BASE + "[budget]\nevaluations = 1\n[variables]\n"
        "time_cool_M = { low = 100, high = 1000 }\ntime_heat_M = { low = 100, high = 1000 }\n",
        "spec.toml",
    )
    design = load_design(spec, tmp_path / "study")
    design.out.mkdir()
    row = pd.Series({"trial": 0, "time_cool_M": 300.0, "time_heat_M": 300.0})
    result = refine(design, row, steps=1, dt=2.0)
    first, last = result.history[0], result.history[-1]
    assert set(first["gradient"]) == {"time_cool_M", "time_heat_M"}
    assert last["objective"] >= first["objective"]
    cfg = registry.load_scenario(result.path)
    assert cfg.protocol.step_times["cool M"] == pytest.approx(last["values"]["time_cool_M"])
    assert 100.0 <= cfg.protocol.step_times["heat M"] <= 1000.0
