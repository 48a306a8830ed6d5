"""Free swelling of a cube after a temperature jump (docs/model.md §9.1, the gLSM validation).

A free cube of ``size``³ elements starts as the as-prepared lattice scaled by the homogeneous
equilibrium stretch lam(T0) (an exact equilibrium of the free cube), is relaxed at T0 (phase
"equilibrate", which ends at once when the start is at rest), then the temperature jumps to
T1 (phase "jump") and the gel relaxes until its largest node speed is below ``rest_speed`` or
``t_end`` tau0 have passed. The final size is compared with the homogeneous equilibrium root
lam(T1) of :mod:`gelbots.equilibrium`; the gLSM must converge to it (docs/model.md §9.1).

Default materials (documented choice):

* without loops (``loops = 0``): the thermo default of docs/model.md §11, phi0 = 0.1,
  c0 v0 = 1e-3, FJC strands with n = 4;
* with loops (``loops = l > 0``): a gel in which the loops unfold, phi0 = 0.2, c0 v0 = 1e-3,
  n = 4, gamma0/b = 1, kappa = 1e3 (the walking-bot default; docs/model.md §11: "loops need larger
  phi0"). Defaults: lam(30 °C) = 1.1748, lam(15 °C) = 1.8370 for l = 4.

Each parameter can be overridden. Which equilibrium is "the" one when several stable roots
exist (hysteresis, report Fig. 4): the stable root the relaxation reaches, i.e. the one not
separated from the start by an unstable root (:func:`reachable_equilibrium`); lam(T0) is the
one reachable from the as-prepared state lam = 1.

Run directory (:func:`run`): ``meta.json``, ``series.h5`` + ``series.xdmf``,
``checkpoints/``, ``stretch.png`` (size lam against time, lam(T1) dashed), ``summary.json``.
The module is also the ``free_swelling`` kind of scenario files (:data:`PLUGIN`): one box gel
of [[gels]] under the file's protocol, summarised by its final stretch ``lam_final`` (the
headline) against the equilibrium it relaxes to at the last step's temperature.

Units: lengths in Delta0, time in tau0 (and seconds, tau0 = ``tau0_seconds``), °C.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
from pydantic import Field, model_validator

from gelbots import engine, lattice
from gelbots.config import (
    NonNegativeFloat,
    PositiveFloat,
    SpecModel,
    StrictModel,
    Temperature,
    rule,
)
from gelbots.engine import Numerics, State
from gelbots.equilibrium import free_swelling_roots
from gelbots.errors import GelbotsInputError, SimulationError, require
from gelbots.io import read_frame, read_times
from gelbots.memory import memory_problem
from gelbots.physics.material import GelMaterial
from gelbots.plotting.timeseries import plot_stretch_history
from gelbots.run.directory import RunOutcome
from gelbots.run.loop import Phase
from gelbots.scenarios._common import run_spec, run_statistics, write_summary
from gelbots.scenarios.base import (
    Built,
    RunData,
    ScenarioPlugin,
    ScenarioTable,
    mean_stretch,
    stretch_figure,
)
from gelbots.scenarios.custom import build_gels
from gelbots.units import TAU0_SECONDS

if TYPE_CHECKING:
    from gelbots.scenarios.registry import ScenarioConfig

SCENARIO = "swell-cube"
PLAIN_DEFAULTS = {"phi0": 0.1, "c0": 1e-3, "n": 4.0, "gamma_over_b": 1.0, "kappa": 1e4}
LOOP_DEFAULTS = {"phi0": 0.2, "c0": 1e-3, "n": 4.0, "gamma_over_b": 1.0, "kappa": 1e3}
#: The spec fields that override the default material (:func:`default_material`).
MATERIAL_FIELDS = tuple(PLAIN_DEFAULTS)
#: Adaptive explicit stepping (dt grows to 4 tau0, docs/model.md §4.6).
DEFAULT_NUMERICS = Numerics()
STRETCH_FIGURE = "stretch.png"


def default_material(loops: float, **overrides: float | None) -> GelMaterial:
    """The documented default gel for a loop length, with overrides.

    Parameters
    ----------
    loops : float
        Kuhn segments per loop l (0: no loops).
    **overrides : float or None
        ``phi0``, ``c0``, ``n``, ``gamma_over_b``, ``kappa``; None keeps the default.

    Returns
    -------
    GelMaterial
        :data:`LOOP_DEFAULTS` when ``loops > 0``, else :data:`PLAIN_DEFAULTS`, updated.
    """
    require(0.0 <= loops < math.inf, "loops", loops, "must be >= 0 (Kuhn segments per loop)")
    base = dict(LOOP_DEFAULTS if loops > 0 else PLAIN_DEFAULTS)
    unknown = set(overrides) - set(base)
    if unknown:
        raise GelbotsInputError(f"unknown material parameter(s) {sorted(unknown)}")
    base.update({k: float(v) for k, v in overrides.items() if v is not None})
    return GelMaterial(l=float(loops), **base)


def reachable_equilibrium(material: GelMaterial, temperature_c: float, lam_start: float) -> float:
    """The stable free-swelling root a gel relaxing from ``lam_start`` reaches.

    Parameters
    ----------
    material : GelMaterial
    temperature_c : float
        °C.
    lam_start : float
        Stretch the relaxation starts from.

    Returns
    -------
    float
        The stable root with no unstable root between it and ``lam_start``.

    Raises
    ------
    SimulationError
        If no stable root exists.
    """
    roots = free_swelling_roots(material, temperature_c)
    unstable = [r.lam for r in roots if not r.stable]
    for root in sorted((r for r in roots if r.stable), key=lambda r: abs(r.lam - lam_start)):
        low, high = sorted((root.lam, lam_start))
        if not any(low < u < high for u in unstable):
            return root.lam
    raise SimulationError(f"no stable free-swelling equilibrium at {temperature_c} °C")


class MaterialOverrides(StrictModel):
    """Overrides of the default material of :func:`default_material` (None: the default)."""

    phi0: float | None = Field(None, gt=0, lt=1, description="As-prepared polymer fraction.")
    c0: PositiveFloat | None = Field(None, description="Strand density c0 v0.")
    n: PositiveFloat | None = Field(None, description="Kuhn segments per strand.")
    gamma_over_b: PositiveFloat | None = Field(None, description="Bell sensitivity gamma0/b.")
    kappa: PositiveFloat | None = Field(None, description="Closure ratio k_f0/(k_r0 b^3).")

    def material_with(self, loops: float) -> GelMaterial:
        """:func:`default_material` for ``loops`` with these overrides."""
        return default_material(loops, **{k: getattr(self, k) for k in MATERIAL_FIELDS})


def valid_material(overrides: MaterialOverrides, loops: float) -> None:
    """Inside a model validator: fail unless the overrides give a valid material for
    ``loops`` (the material's own rule, e.g. a combination the fields cannot check)."""
    try:
        overrides.material_with(loops)
    except GelbotsInputError as error:
        rule(False, str(error))


class FreeSwellingSpec(MaterialOverrides, SpecModel):
    """Parameters of the free-swelling cube (validated; errors name the field).

    Parameters
    ----------
    size : int
        Elements per edge (>= 1); ``size``³ elements.
    t0_c, t1_c : float
        Temperature before and after the jump, °C, in [0, 100].
    loops : float
        Kuhn segments per loop (0: no loops); selects the default material.
    phi0, c0, n, gamma_over_b, kappa : float or None
        Material overrides (None: the default of :func:`default_material`).
    t_end : float
        Longest time after the jump, tau0 (the run stops earlier at rest).
    rest_speed : float
        Rest criterion, max node speed in Delta0/tau0. Default 1e-8, tighter than the 1e-6 of
        docs/model.md §4.6: the 8³ default cube then matches the equilibrium root to 6e-8
        (1e-6 gives 6e-6) for 40 % more simulated time.
    observe_every : float
        Observation interval (rest and stop checks), tau0.
    frame_every : float
        Series frame interval, tau0 (the end of each phase is always recorded).
    checkpoint_every : float
        Checkpoint interval, tau0.
    tau0_seconds : float
        Seconds per tau0 (docs/model.md §1).
    """

    size: int = Field(8, ge=1, strict=True)
    t0_c: Temperature = 30.0
    t1_c: Temperature = 15.0
    loops: NonNegativeFloat = 4.0
    t_end: PositiveFloat = 20000.0
    rest_speed: PositiveFloat = 1e-8
    observe_every: PositiveFloat = 10.0
    frame_every: PositiveFloat = 10.0
    checkpoint_every: PositiveFloat = 500.0
    tau0_seconds: PositiveFloat = TAU0_SECONDS

    @model_validator(mode="after")
    def _valid_material(self) -> FreeSwellingSpec:
        problem = memory_problem([(self.size,) * 3])
        rule(problem is None, f"size: {problem}")
        valid_material(self, self.loops)
        return self

    @property
    def material(self) -> GelMaterial:
        """The gel material (:func:`default_material` with this spec's overrides)."""
        return self.material_with(self.loops)

    def parameters(self) -> dict[str, Any]:
        """JSON-serialisable parameters (``FreeSwellingSpec(**spec.parameters())`` rebuilds it)."""
        return self.model_dump()


@dataclass(frozen=True)
class FreeSwellingSetup:
    """A built free-swelling run.

    Attributes
    ----------
    spec : FreeSwellingSpec
    material : GelMaterial
    lam_initial : float
        Homogeneous equilibrium stretch at T0 (the start).
    lam_equilibrium : float
        Homogeneous equilibrium stretch at T1 (the target).
    phases : tuple of Phase
        "equilibrate" (T0) and "jump" (T1).
    initial_state : State
    """

    spec: FreeSwellingSpec
    material: GelMaterial
    lam_initial: float
    lam_equilibrium: float
    phases: tuple[Phase, ...]
    initial_state: State


def build(spec: FreeSwellingSpec, numerics: Numerics = DEFAULT_NUMERICS) -> FreeSwellingSetup:
    """World, phases and initial state of the free-swelling cube.

    Parameters
    ----------
    spec : FreeSwellingSpec
    numerics : Numerics

    Returns
    -------
    FreeSwellingSetup
    """
    material = spec.material
    lam0 = reachable_equilibrium(material, spec.t0_c, 1.0)
    lam1 = reachable_equilibrium(material, spec.t1_c, lam0)
    gel = lattice.box((spec.size,) * 3, material, name="cube", region="cube")
    world = lattice.make_world(gel, spec.t0_c)
    phases = (
        Phase("equilibrate", world, spec.t_end, spec.observe_every, spec.rest_speed),
        Phase(
            "jump", world.with_schedule(spec.t1_c), spec.t_end, spec.observe_every, spec.rest_speed
        ),
    )
    positions = [lam0 * np.asarray(gel.reference_positions)]
    state = engine.init_state(world, numerics, positions=positions)
    return FreeSwellingSetup(spec, material, lam0, lam1, phases, state)


def cube_stretch(positions, volumes) -> tuple[float, float]:
    """Two measures of a cube's size relative to the as-prepared state.

    Parameters
    ----------
    positions : array, shape (3, N+1, N+1, N+1)
        Node positions, Delta0.
    volumes : array, shape (N, N, N)
        Element volumes, Delta0^3.

    Returns
    -------
    lam_volume : float
        Mean of V(m)^(1/3) over the elements.
    lam_edge : float
        Mean over x, y, z of (mean coordinate of the + face nodes - that of the - face
        nodes) / N.
    """
    x = np.asarray(positions, dtype=float)
    size = x.shape[1] - 1
    edges = [
        (np.take(x[a], -1, axis=a).mean() - np.take(x[a], 0, axis=a).mean()) / size
        for a in range(3)
    ]
    return float(np.mean(np.cbrt(np.asarray(volumes)))), float(np.mean(edges))


def stretch_history(series_path: str | Path) -> dict[str, np.ndarray]:
    """lam_volume and lam_edge (:func:`cube_stretch`) of every frame of a cube's series.

    Returns
    -------
    dict
        ``time`` (tau0), ``lam_volume``, ``lam_edge``: arrays (F,).
    """
    times, _ = read_times(series_path)
    values = []
    for k in range(len(times)):
        gel = read_frame(series_path, k).gels[0]
        values.append(cube_stretch(gel.positions, gel.element_fields["volume"]))
    lam = np.asarray(values, dtype=float).reshape(-1, 2)
    return {"time": times, "lam_volume": lam[:, 0], "lam_edge": lam[:, 1]}


def summarize(setup: FreeSwellingSetup, outcome: RunOutcome) -> dict[str, Any]:
    """Final size against the equilibrium, and run statistics (the summary.json content)."""
    state = outcome.state
    observables = engine.observe(setup.phases[-1].world, state)
    lam_volume, lam_edge = cube_stretch(
        np.asarray(state.positions[0]), observables["gels"][0]["volume"]
    )
    target = setup.lam_equilibrium
    return {
        "scenario": SCENARIO,
        "parameters": setup.spec.parameters(),
        "material": dataclasses.asdict(setup.material),
        "lam_initial": setup.lam_initial,
        "lam_equilibrium": target,
        "lam_volume": lam_volume,
        "lam_edge": lam_edge,
        "relative_difference_volume": lam_volume / target - 1.0,
        "relative_difference_edge": lam_edge / target - 1.0,
        "at_rest": outcome.records[-1].at_rest,
        "max_speed": float(observables["max_speed"]),
    } | run_statistics(outcome, setup.spec.tau0_seconds)


def run(
    spec: FreeSwellingSpec,
    run_dir: str | Path,
    numerics: Numerics = DEFAULT_NUMERICS,
    sinks: Sequence[Callable] = (),
    stop: Callable[[], bool] | None = None,
    resume: bool = False,
    overwrite: bool = False,
) -> dict[str, Any]:
    """Run the free-swelling cube in a run directory and write its figure and summary.

    Parameters
    ----------
    spec : FreeSwellingSpec
    run_dir : path-like
    numerics : Numerics
    sinks : sequence of callables
        Extra sinks (progress bar).
    stop : callable, optional
        Stop flag (:func:`gelbots.run.signals.interrupt_on_signals`).
    resume : bool
        Continue the run in ``run_dir`` from its newest checkpoint.
    overwrite : bool
        Replace a previous run in ``run_dir``.

    Returns
    -------
    dict
        The summary (also in ``summary.json``).

    Raises
    ------
    gelbots.run.signals.RunInterrupted, gelbots.engine.StepFailure
        As :func:`gelbots.run.loop.run_phases`.
    """
    setup = build(spec, numerics)
    outcome = run_spec(SCENARIO, spec, setup, run_dir, numerics, sinks, stop, resume, overwrite)
    history = stretch_history(outcome.series_path)
    plot_stretch_history(
        outcome.run_dir / STRETCH_FIGURE,
        history["time"],
        {
            r"mean $V^{1/3}$": history["lam_volume"],
            "cube edge / size": history["lam_edge"],
        },
        references={
            f"equilibrium λ({spec.t1_c:g} °C) = {setup.lam_equilibrium:.5f}": (
                setup.lam_equilibrium
            ),
        },
        seconds_per_tau0=spec.tau0_seconds,
        title=f"free cube {spec.size}³, {spec.t0_c:g} → {spec.t1_c:g} °C, l = {spec.loops:g}",
    )
    return write_summary(outcome, summarize(setup, outcome), figure=STRETCH_FIGURE)


def spec_from_mapping(parameters: Mapping[str, Any]) -> FreeSwellingSpec:
    """Rebuild a spec from :meth:`FreeSwellingSpec.parameters` (e.g. from meta.json)."""
    return FreeSwellingSpec(**parameters)


# ---------------------------------------------------------------------------------------------
# The free_swelling kind of scenario files


class FreeSwellingScenario(ScenarioTable):
    """One box gel, no plates; summary: final stretch vs the free-swelling equilibrium."""

    kind: Literal["free_swelling"] = "free_swelling"

    def check(self, config: ScenarioConfig) -> None:
        """The [[gels]] checks, and: exactly one box gel, no plates, no boundary conditions."""
        super().check(config)
        rule(
            len(config.gels) == 1 and config.gels[0].kind == "box",
            "scenario.kind = 'free_swelling' needs exactly one gel of kind 'box'",
        )
        rule(config.plates is None, "scenario.kind = 'free_swelling' takes no [plates]")
        rule(
            not config.boundaries,
            "scenario.kind = 'free_swelling' takes no [[boundaries]] (the gel swells freely)",
        )


def file_metrics(config: ScenarioConfig, built: Built, data: RunData) -> dict[str, Any]:
    """Final stretch of the gel against the equilibrium it relaxes to at the last step's
    temperature (:func:`reachable_equilibrium` from the start stretch)."""
    gel = built.world.gels[0]
    temperature = data.steps[-1][3][config.region_names()[0]]
    first, last = data.frames[0][0], data.frames[-1][0]
    lam_start = mean_stretch(first.element_fields["volume"], first.mask)
    lam_final = mean_stretch(last.element_fields["volume"], last.mask)
    target = reachable_equilibrium(gel.materials[0], temperature, lam_start)
    return {
        "temperature_final": temperature,
        "lam_initial": lam_start,
        "lam_final": lam_final,
        "lam_equilibrium": target,
        "relative_difference": lam_final / target - 1.0,
    }


PLUGIN = ScenarioPlugin(
    table=FreeSwellingScenario,
    headline="lam_final",
    build=build_gels,
    summarize=file_metrics,
    figures=lambda config, built, data, summary: stretch_figure(
        config, built, data, {"equilibrium": summary["lam_equilibrium"]}
    ),
)
