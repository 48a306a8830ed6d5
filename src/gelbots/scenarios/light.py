"""Scenario kinds of light-driven gels (docs/light.md): ``photomask`` and ``raster``.

Both take their gels from [[gels]] (:func:`gelbots.scenarios.custom.build_gels`) and need a
``[light]`` table (:func:`gelbots.scenarios.base.apply_light`).

* ``photomask``: a gel lit through a mask (or any pattern) until it takes the pattern's
  shape. At the end, the elements are split into *lit* (Z above half the steady Z of full
  light) and *dark* (Z below a tenth of it); summary: the median stretch V^(1/3) of each,
  the free-swelling roots of a lit and a dark gel at the final temperature (lit: with
  chi_SP Z_ss at the lit elements' median local intensity, light eq. 2) and their relative
  differences; headline ``lit_dark_ratio`` (lit over dark median stretch).
* ``raster``: a gel on a frictional plate under a band of light swept repeatedly in one
  direction (a band source with ``motion = "repeat"``). Summary: the centroid displacement
  along the band's axis from the first lit frame to the end, the number of sweeps, and the
  headline ``displacement_per_sweep``, signed along the sweep (negative: the gel moves against
  the sweep), with the sweep period and the gel's relaxation time to compare.

Figures: ``stretch.png``, and ``light.png`` (the final 3D shape coloured by Z, with the lit
part of the light pattern drawn on the plane below the gel) or, for ``raster``,
``raster.png`` (centroid against time with the sweeps marked). Units: lengths in Δ0, time in
τ0.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Literal

import numpy as np

from gelbots.config import BandLight, MaskLight, rule
from gelbots.scenarios.base import RunData, ScenarioPlugin, ScenarioTable, stretch_figure
from gelbots.scenarios.custom import build_gels

if TYPE_CHECKING:
    from gelbots.scenarios.base import Built
    from gelbots.scenarios.registry import ScenarioConfig

LIGHT_FIGURE = "light.png"
RASTER_FIGURE = "raster.png"
LIT_LEVEL, DARK_LEVEL = 0.5, 0.1  # fractions of Z_ss(I = 1) that mark lit and dark elements


class PhotomaskScenario(ScenarioTable):
    """Gels lit through a pattern; summary: lit and dark stretch against their free roots."""

    kind: Literal["photomask"] = "photomask"

    def check(self, config: ScenarioConfig) -> None:
        """The [[gels]] checks, and a [light] table."""
        super().check(config)
        rule(config.light is not None, "scenario.kind = 'photomask' needs a [light] table")


class RasterScenario(ScenarioTable):
    """A gel under a repeatedly swept band of light; summary: displacement per sweep."""

    kind: Literal["raster"] = "raster"

    def check(self, config: ScenarioConfig) -> None:
        """The [[gels]] checks, one gel, and a [light] band swept with motion 'repeat'."""
        super().check(config)
        rule(len(config.gels) == 1, "scenario.kind = 'raster' needs exactly one gel")
        rule(
            config.light is not None and _sweeping_band(config) is not None,
            "scenario.kind = 'raster' needs a [light] source of kind 'band' with motion = 'repeat'",
        )


def _sweeping_band(config: ScenarioConfig) -> BandLight | None:
    for source in config.light.sources:
        if isinstance(source, BandLight) and source.motion == "repeat":
            return source
    return None


def _elements(data: RunData, frame: int, name: str) -> np.ndarray:
    """A field of every active element of every gel in one frame, flattened."""
    return np.concatenate([g.element_fields[name][g.mask] for g in data.frames[frame]])


def photomask_metrics(config: ScenarioConfig, built: Built, data: RunData) -> dict[str, Any]:
    """Lit and dark stretch at the end, the free roots they approach, headline
    ``lit_dark_ratio``."""
    from gelbots.equilibrium import free_swelling_stretch
    from gelbots.physics.light import PhotoParameters

    parameters = PhotoParameters(
        config.light.k_light, config.light.k_dark, config.light.chi_sp, config.light.absorbance
    )
    z = _elements(data, -1, "Z")
    intensity = _elements(data, -1, "light")
    stretch = np.cbrt(_elements(data, -1, "volume"))
    temperature = _elements(data, -1, "temperature")
    full = float(parameters.steady_fraction(1.0))
    lit, dark = z > LIT_LEVEL * full, z < DARK_LEVEL * full
    if not (lit.any() and dark.any()):
        return {"lit_elements": int(lit.sum()), "dark_elements": int(dark.sum())} | {
            "lit_dark_ratio": float("nan")
        }
    material = built.world.gels[0].materials[0]
    lit_intensity = float(np.median(intensity[lit]))
    t_lit, t_dark = float(np.median(temperature[lit])), float(np.median(temperature[dark]))
    lit_root = free_swelling_stretch(
        material,
        t_lit,
        branch="collapsed",
        chi_shift=float(parameters.steady_chi_shift(lit_intensity)),
    )
    dark_root = free_swelling_stretch(material, t_dark)
    lit_stretch, dark_stretch = float(np.median(stretch[lit])), float(np.median(stretch[dark]))
    return {
        "lit_elements": int(lit.sum()),
        "dark_elements": int(dark.sum()),
        "lit_intensity": lit_intensity,
        "lit_stretch": lit_stretch,
        "dark_stretch": dark_stretch,
        "lit_root": lit_root,
        "dark_root": dark_root,
        "lit_relative_difference": lit_stretch / lit_root - 1.0,
        "dark_relative_difference": dark_stretch / dark_root - 1.0,
        "lit_dark_ratio": lit_stretch / dark_stretch,
    }


def _centroid(frame_gels, axis: int) -> float:
    """Polymer-mass centroid of one gel frame along ``axis`` (phi V = phi0 V0 per element)."""
    (gel,) = frame_gels
    r = gel.positions[axis]
    centres = (
        sum(
            r[a : r.shape[0] - 1 + a, b : r.shape[1] - 1 + b, c : r.shape[2] - 1 + c]
            for a in (0, 1)
            for b in (0, 1)
            for c in (0, 1)
        )
        / 8.0
    )
    mass = (gel.element_fields["phi"] * gel.element_fields["volume"])[gel.mask]
    return float(np.sum(centres[gel.mask] * mass) / np.sum(mass))


def raster_motion(config: ScenarioConfig, data: RunData) -> dict[str, Any]:
    """Centroid history along the band's axis, the sweeps (period, first start, count from the
    first lit frame to the end) and the frame the displacement is measured from."""
    band = _sweeping_band(config)
    axis = "xyz".index(band.axis)
    centroid = np.array([_centroid(gels, axis) for gels in data.frames])
    lit = [
        k
        for k, gels in enumerate(data.frames)
        if any(np.nanmax(g.element_fields["light"]) > 0 for g in gels)
    ]
    span = band.bounds[1] - band.bounds[0]
    period = span / abs(band.speed)
    # the band jumps back to its first bound when its path wraps (profiles.sweep_path)
    travelled = (band.position - band.bounds[0]) % span
    wrap = (span - travelled if band.speed > 0 else travelled) / abs(band.speed)
    first_start = wrap % period
    if not lit:
        return {
            "centroid": centroid,
            "first_lit": None,
            "sweeps": 0.0,
            "period": period,
            "first_start": first_start,
        }
    first = max(lit[0] - 1, 0)
    sweeps = (data.times[-1] - data.times[first]) / period
    return {
        "centroid": centroid,
        "first_lit": first,
        "sweeps": float(sweeps),
        "period": period,
        "first_start": first_start,
    }


def raster_metrics(config: ScenarioConfig, built: Built, data: RunData) -> dict[str, Any]:
    """Displacement per sweep along the sweep direction (headline), sweeps, period."""
    band = _sweeping_band(config)
    motion = raster_motion(config, data)
    direction = float(np.sign(band.speed))
    if motion["first_lit"] is None or motion["sweeps"] <= 0:
        displacement = float("nan")
    else:
        displacement = float(motion["centroid"][-1] - motion["centroid"][motion["first_lit"]])
    return {
        "sweep_axis": band.axis,
        "sweep_direction": direction,
        "sweep_period": float(motion["period"]),
        "sweeps": motion["sweeps"],
        "displacement": displacement,
        "displacement_per_sweep": direction * displacement / motion["sweeps"]
        if motion["sweeps"] > 0
        else float("nan"),
    }


def _mask_rectangles(config: ScenarioConfig):
    """(image, lower, upper) of every mask source, for the figure."""
    from gelbots.stimuli.light import load_photomask

    return [
        (load_photomask(s.file), s.lower, s.upper)
        for s in config.light.sources
        if isinstance(s, MaskLight)
    ]


def photomask_figures(config: ScenarioConfig, built: Built, data: RunData, summary) -> list:
    """``stretch.png`` and ``light.png``."""
    from gelbots.plotting.light import plot_lit_shape

    gels = data.frames[-1]
    path = plot_lit_shape(
        data.run_dir / LIGHT_FIGURE,
        [(g.positions, g.mask, g.element_fields["Z"]) for g in gels],
        _mask_rectangles(config),
        title=f"{config.title}: t = {data.times[-1]:.0f} τ0",
    )
    return [*stretch_figure(config, built, data), path]


def raster_figures(config: ScenarioConfig, built: Built, data: RunData, summary) -> list:
    """``stretch.png`` and ``raster.png``."""
    from gelbots.plotting.light import plot_raster

    motion = raster_motion(config, data)
    band = _sweeping_band(config)
    path = plot_raster(
        data.run_dir / RASTER_FIGURE,
        data.times,
        motion["centroid"],
        motion["period"],
        motion["first_start"],
        axis=band.axis,
        per_sweep=summary["displacement_per_sweep"],
        title=config.title,
    )
    return [*stretch_figure(config, built, data), path]


PHOTOMASK = ScenarioPlugin(
    table=PhotomaskScenario,
    headline="lit_dark_ratio",
    build=build_gels,
    summarize=photomask_metrics,
    figures=photomask_figures,
)
RASTER = ScenarioPlugin(
    table=RasterScenario,
    headline="displacement_per_sweep",
    build=build_gels,
    summarize=raster_metrics,
    figures=raster_figures,
)

__all__ = [
    "PHOTOMASK",
    "RASTER",
    "PhotomaskScenario",
    "RasterScenario",
    "photomask_metrics",
    "raster_metrics",
    "raster_motion",
]
