"""The forward-mode derivatives of the stride and the speed (gelbots.design.gradient) against
central finite differences, on the small bot (2x2x4 end blocks, 6x2x2 middle, no loops), one
short gait cycle at a fixed time step."""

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


@pytest.mark.slow
def test_jvp_of_stride_and_speed_matches_central_differences():
    path = gait_path(SMALL, {"cool M": 400.0, "heat M": 400.0}, 200.0, cycles=1, dt=2.0)
    names = ["cold", "time_cool_M", "time_heat_L"]
    point = np.array([15.0, 401.0, 151.0])  # durations off the 2 τ0 grid: smooth in them
    steps = {"cold": 1e-4, "time_cool_M": 1e-2, "time_heat_L": 1e-2}  # the path has kinks
    linearized = directional(path, names)  # (contacts, landing steps): small steps
    zero = jnp.zeros(3)
    values, _ = linearized(jnp.asarray(point), zero)
    assert values[3] == 0.0 and values[0] > 0.1  # no failure; the bot walks forwards
    for k, name in enumerate(names):
        _, derivative = linearized(jnp.asarray(point), zero.at[k].set(1.0))
        shift = np.zeros(3)
        shift[k] = steps[name]
        plus, _ = linearized(jnp.asarray(point + shift), zero)
        minus, _ = linearized(jnp.asarray(point - shift), zero)
        central = (np.asarray(plus[:2]) - np.asarray(minus[:2])) / (2 * steps[name])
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
