"""The light examples, reduced: stripes of a mask reach the lit and dark free roots, a swept
band moves a gel on a frictional plate against the sweep (docs/light.md)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from gelbots import scenario_run
from gelbots.scenarios import registry

# Both tests run lit scenarios to rest (over 30 s each on 2 cores).
pytestmark = pytest.mark.slow

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def _run(name: str, overrides, tmp_path) -> dict:
    cfg = registry.load_scenario(EXAMPLES / name, [*overrides, "outputs.figures=false"])
    return scenario_run.run_scenario(cfg, tmp_path / "run").summary


@pytest.mark.slow
def test_wide_mask_stripes_reach_the_lit_and_dark_free_roots(tmp_path):
    """A bar under the four-stripe mask (stripes of 6 elements, 3 wide): away from the
    borders (the medians of the lit and the dark elements) the stretch is within 2 % of the
    free-swelling roots of a lit (chi0 + chi_SP Z_ss at the local intensity) and a dark gel."""
    summary = _run(
        "light_photomask.toml",
        [
            "gels.0.size=[24, 3, 1]",
            "gels.0.origin=[-13.58, -1.7, 0]",
            "protocol.steps.1.until_rest.cap=400",
            "outputs.series_every=100",
        ],
        tmp_path,
    )
    assert summary["lit_elements"] > 20 and summary["dark_elements"] > 20
    assert abs(summary["lit_relative_difference"]) < 0.02
    assert abs(summary["dark_relative_difference"]) < 0.02
    assert summary["lit_root"] < 0.6 * summary["dark_root"]  # the light collapses the gel


@pytest.mark.slow
def test_rastering_moves_the_gel_against_the_sweep(tmp_path):
    """Two sweeps of the band over a short bar: the centroid moves the same way each sweep,
    against the sweep (negative along it), by a tenth of an element or more."""
    summary = _run(
        "light_raster.toml",
        ["gels.0.size=[8, 2, 1]", "protocol.steps.1.duration=520", "outputs.series_every=20"],
        tmp_path,
    )
    assert summary["sweeps"] == 2.0
    assert summary["displacement_per_sweep"] < -0.1
    assert np.isfinite(summary["sweep_period"]) and summary["sweep_period"] == 260.0
