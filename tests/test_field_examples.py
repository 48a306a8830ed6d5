"""The temperature-field examples show what their headers say (full runs through the CLI)."""

from __future__ import annotations

import numpy as np
import pytest
from test_cli_run import EXAMPLES
from test_config import cli

from gelbots.equilibrium import free_swelling_stretch
from gelbots.io import read_frame, read_times
from gelbots.physics.material import GelMaterial


def _run(name, out, capsys):
    code, _, stderr = cli(["run", str(EXAMPLES / name), "--out", str(out), "--quiet"], capsys)
    assert code == 0, stderr
    assert (out / "fields.png").is_file() and (out / "stretch.png").is_file()
    return out / "series.h5"


@pytest.mark.slow
def test_gradient_gel_follows_the_local_free_swelling_root(tmp_path, capsys):
    """Every element of the bar ends near the free-swelling stretch of its own temperature."""
    series = _run("gradient_gel.toml", tmp_path / "gradient", capsys)
    gel = read_frame(series, -1).gels[0]
    temperature = gel.element_fields["temperature"][gel.mask]
    stretch = np.cbrt(gel.element_fields["volume"][gel.mask])
    material = GelMaterial(phi0=0.1, c0=1e-3, n=4)
    roots = np.array([free_swelling_stretch(material, float(t)) for t in temperature])
    assert temperature.min() < 15.5 and temperature.max() > 29.0  # 15 -> 30 °C along the bar
    np.testing.assert_allclose(stretch, roots, rtol=0.03)
    assert stretch.max() > 1.15 and stretch.min() < 1.0  # a wedge: swollen cold, shrunk warm


@pytest.mark.slow
def test_warm_band_collapses_the_blocks_one_after_the_other(tmp_path, capsys):
    series = _run("warm_band_bot.toml", tmp_path / "band", capsys)
    times = read_times(series)[0]
    frames = [read_frame(series, k).gels[0] for k in range(len(times))]
    region = frames[0].element_fields["region"]  # 0 = L, 1 = M, 2 = R
    stretch = np.array(
        [
            [np.mean(np.cbrt(f.element_fields["volume"][f.mask & (region == r)])) for r in range(3)]
            for f in frames
        ]
    )
    band_on = np.searchsorted(times, 3000.0)
    swollen, passing = stretch[band_on], stretch[band_on:]
    lowest = passing.min(axis=0)
    when = times[band_on:][passing.argmin(axis=0)]
    assert when[0] < when[1] < when[2]  # L, then M, then R
    assert np.all(lowest < swollen - 0.2)  # each block collapses when the band is on it
    np.testing.assert_allclose(stretch[-1], swollen, rtol=0.02)  # and swells back behind it
