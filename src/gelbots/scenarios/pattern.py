"""The patterned gel of report Fig. 1: sections with and without loops, cooled from 30 to 15 °C.

A bar of ``sections`` sections along x (report: eight), each ``section_size`` elements; loops
are in alternate sections (``loops_first``: sections 0, 2, ...; default 1, 3, ...). The loop
sections use the loop material of :func:`gelbots.scenarios.free_swelling.default_material`
(phi0 = 0.2, c0 v0 = 1e-3, n = 4, l = 4, gamma0/b = 1, kappa = 1e3), the others the same gel
without loops (l = 0). The bar starts as the as-prepared lattice scaled by the loop-free
equilibrium lam(T0), relaxes at T0 (phase "equilibrate") to rest, then the temperature drops
to T1 (phase "cool") and it relaxes to rest again. On cooling the loops unfold, so the loop
sections swell more than the others (homogeneous equilibria for the defaults: 1.175 -> 1.837
with loops, 1.147 -> 1.435 without); being bonded to each other, the sections cannot reach
their free sizes exactly.

Run directory (:func:`run`): ``meta.json``, ``series.h5`` + ``series.xdmf``, ``checkpoints/``,
``pattern_3d.png`` (initial and final shape, coloured by region kind and by p_U),
``sections.png`` (section stretch along x against time), ``summary.json`` (per-section length,
volume and p_U at the end of both phases, and their changes). Units: lengths in Delta0,
volumes in Delta0^3, time in tau0 (and seconds), °C.

The module is also the ``pattern`` kind of scenario files (:data:`PLUGIN`): one gel of kind
'pattern' of [[gels]] under the file's protocol, summarised by the final stretch of every
section and the headline ``stretch_ratio_loops_plain``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
from pydantic import Field, model_validator

from gelbots import engine, lattice
from gelbots.config import PositiveFloat, Size3, SpecModel, Temperature, rule
from gelbots.engine import Numerics, State
from gelbots.io import read_frame, read_times
from gelbots.memory import memory_problem
from gelbots.physics.material import GelMaterial
from gelbots.plotting.shapes3d import Gel3DPanel, gel_3d_figure
from gelbots.plotting.timeseries import plot_stretch_history, save_stacked
from gelbots.plotting.walk import LOOP_COLORS
from gelbots.run.directory import RunOutcome
from gelbots.run.loop import Phase
from gelbots.scenarios._common import run_spec, run_statistics, write_summary
from gelbots.scenarios.base import (
    Built,
    RunData,
    ScenarioPlugin,
    ScenarioTable,
    region_stretch,
    stretch_figure,
)
from gelbots.scenarios.custom import build_gels
from gelbots.scenarios.free_swelling import (
    DEFAULT_NUMERICS,
    MaterialOverrides,
    reachable_equilibrium,
    valid_material,
)
from gelbots.units import TAU0_SECONDS

SCENARIO = "pattern"
SHAPES_FIGURE = "pattern_3d.png"
SECTIONS_FIGURE = "sections.png"
KINDS = ("no loops", "loops")

if TYPE_CHECKING:
    from gelbots.scenarios.registry import ScenarioConfig


class PatternSpec(MaterialOverrides, SpecModel):
    """Parameters of the patterned gel (validated; errors name the field).

    Parameters
    ----------
    sections : int
        Number of sections along x (report Fig. 1: 8), >= 1.
    section_size : sequence of 3 int
        Elements of one section along x, y, z (each >= 1).
    t0_c, t1_c : float
        Temperature of the equilibration and after cooling, °C.
    loops : float
        Kuhn segments per loop in the loop sections (> 0).
    loops_first : bool
        Loops in sections 0, 2, 4, ... (True) or 1, 3, 5, ... (False).
    phi0, c0, n, gamma_over_b, kappa : float or None
        Material overrides for both kinds of section (None: the loop default).
    t_equilibrate, t_end : float
        Longest duration of the equilibration and of the cooled phase, tau0.
    rest_speed : float
        Rest criterion (max node speed, Delta0/tau0) that ends each phase.
    observe_every : float
        Observation interval (rest and stop checks), tau0.
    frame_every, checkpoint_every : float
        Series frame and checkpoint intervals, tau0.
    tau0_seconds : float
        Seconds per tau0.
    """

    sections: int = Field(8, ge=1, strict=True)
    section_size: Size3 = [3, 3, 3]
    t0_c: Temperature = 30.0
    t1_c: Temperature = 15.0
    loops: PositiveFloat = 4.0
    loops_first: bool = Field(False, strict=True)
    t_equilibrate: PositiveFloat = 5000.0
    t_end: PositiveFloat = 20000.0
    rest_speed: PositiveFloat = 1e-6
    observe_every: PositiveFloat = 25.0
    frame_every: PositiveFloat = 100.0
    checkpoint_every: PositiveFloat = 1000.0
    tau0_seconds: PositiveFloat = TAU0_SECONDS

    @model_validator(mode="after")
    def _valid_material(self) -> PatternSpec:
        (x, y, z) = self.section_size
        problem = memory_problem([(self.sections * x, y, z)])
        rule(problem is None, f"sections, section_size: {problem}")
        valid_material(self, self.loops)
        return self

    @property
    def materials(self) -> tuple[GelMaterial, GelMaterial]:
        """(loop material, the same gel without loops)."""
        loop = self.material_with(self.loops)
        return loop, loop.with_(l=0.0)

    def section_has_loops(self, k: int) -> bool:
        """Whether section ``k`` carries loops."""
        return (k % 2 == 0) == self.loops_first

    def parameters(self) -> dict[str, Any]:
        """JSON-serialisable parameters (:func:`spec_from_mapping` rebuilds the spec)."""
        return self.model_dump()


def spec_from_mapping(parameters: Mapping[str, Any]) -> PatternSpec:
    """Rebuild a spec from :meth:`PatternSpec.parameters` (e.g. from meta.json)."""
    return PatternSpec(**parameters)


@dataclass(frozen=True)
class PatternSetup:
    """A built patterned-gel run.

    Attributes
    ----------
    spec : PatternSpec
    gel : Gel
    equilibria : dict
        Homogeneous free-swelling stretch of each kind (``"loops"``, ``"no loops"``) at T0
        and T1: ``{kind: {"T0": lam, "T1": lam}}``.
    phases : tuple of Phase
        "equilibrate" (T0) and "cool" (T1).
    initial_state : State
    """

    spec: PatternSpec
    gel: lattice.Gel
    equilibria: dict[str, dict[str, float]]
    phases: tuple[Phase, ...]
    initial_state: State


def _equilibria(spec: PatternSpec) -> dict[str, dict[str, float]]:
    result = {}
    for kind, material in zip(("loops", "no loops"), spec.materials, strict=True):
        lam0 = reachable_equilibrium(material, spec.t0_c, 1.0)
        lam1 = reachable_equilibrium(material, spec.t1_c, lam0)
        result[kind] = {"T0": lam0, "T1": lam1}
    return result


def initial_positions(spec: PatternSpec, equilibria: Mapping[str, Mapping[str, float]]):
    """Start positions: each section stretched along x by its kind's lam(T0), y and z by the
    mean of the two kinds (so the equilibration at T0 only has local work to do).

    Returns
    -------
    ndarray, shape (3, Nx+1, Ny+1, Nz+1)
        Delta0.
    """
    sx, sy, sz = spec.section_size
    lam = {kind: values["T0"] for kind, values in equilibria.items()}
    column = [
        lam["loops" if spec.section_has_loops(i // sx) else "no loops"]
        for i in range(spec.sections * sx)
    ]
    x = np.concatenate([[0.0], np.cumsum(column)])
    lateral = 0.5 * (lam["loops"] + lam["no loops"])
    grid = np.meshgrid(
        x, lateral * np.arange(sy + 1.0), lateral * np.arange(sz + 1.0), indexing="ij"
    )
    return np.stack(grid)


def build(spec: PatternSpec, numerics: Numerics = DEFAULT_NUMERICS) -> PatternSetup:
    """Gel, phases and initial state of the patterned gel.

    Parameters
    ----------
    spec : PatternSpec
    numerics : Numerics

    Returns
    -------
    PatternSetup
    """
    loop, plain = spec.materials
    gel = lattice.patterned_sections(
        loop, plain, spec.sections, spec.section_size, spec.loops_first, name="pattern"
    )
    equilibria = _equilibria(spec)
    world = lattice.make_world(gel, spec.t0_c)
    phases = (
        Phase("equilibrate", world, spec.t_equilibrate, spec.observe_every, spec.rest_speed),
        Phase(
            "cool", world.with_schedule(spec.t1_c), spec.t_end, spec.observe_every, spec.rest_speed
        ),
    )
    state = engine.init_state(world, numerics, positions=[initial_positions(spec, equilibria)])
    return PatternSetup(spec, gel, equilibria, phases, state)


def section_measures(spec: PatternSpec, positions, volumes, p_u) -> list[dict[str, Any]]:
    """Length along x, volume and mean p_U of every section.

    Parameters
    ----------
    spec : PatternSpec
    positions : array, shape (3, Nx+1, Ny+1, Nz+1)
        Node positions, Delta0.
    volumes, p_u : arrays, shape (Nx, Ny, Nz)
        Element volumes (Delta0^3) and unfolded fractions.

    Returns
    -------
    list of dict
        Per section: ``section``, ``loops`` (bool), ``length`` (mean x of its right boundary
        node plane minus that of its left one, Delta0), ``volume`` (Delta0^3), ``p_u``.
    """
    x = np.asarray(positions, dtype=float)[0]
    volumes, p_u = np.asarray(volumes, dtype=float), np.asarray(p_u, dtype=float)
    sx = spec.section_size[0]
    out = []
    for k in range(spec.sections):
        cells = slice(k * sx, (k + 1) * sx)
        out.append(
            {
                "section": k,
                "loops": spec.section_has_loops(k),
                "length": float(x[(k + 1) * sx].mean() - x[k * sx].mean()),
                "volume": float(volumes[cells].sum()),
                "p_u": float(p_u[cells].mean()),
            }
        )
    return out


def _kind_mean(sections: Sequence[Mapping[str, Any]], key: str, loops: bool) -> float:
    return float(np.mean([s[key] for s in sections if s["loops"] == loops]))


def _frame_at(series_path: Path, time: float):
    times, _ = read_times(series_path)
    return read_frame(series_path, int(np.argmin(np.abs(times - time)))).gels[0]


def summarize(setup: PatternSetup, outcome: RunOutcome) -> dict[str, Any]:
    """Per-section sizes before and after cooling, and their changes (summary.json content).

    Returns
    -------
    dict
        ``sections``: one dict per section with ``section``, ``loops``, ``initial`` and
        ``final`` measures (:func:`section_measures`), ``length_change`` and
        ``volume_change`` (final / initial); ``length_change_loops`` and
        ``length_change_plain`` (means per kind, same for volume); ``length_ratio_final``
        (mean loop-section length / mean plain-section length after cooling); the
        homogeneous ``equilibria``; run statistics.
    """
    spec = setup.spec
    start = _frame_at(outcome.series_path, outcome.records[0].t_end)
    initial = section_measures(
        spec, start.positions, start.element_fields["volume"], start.element_fields["p_u"]
    )
    final_obs = engine.observe(setup.phases[-1].world, outcome.state)["gels"][0]
    final = section_measures(
        spec, np.asarray(outcome.state.positions[0]), final_obs["volume"], final_obs["p_u"]
    )
    sections = []
    for a, b in zip(initial, final, strict=True):
        sections.append(
            {
                "section": a["section"],
                "loops": a["loops"],
                "initial": {k: a[k] for k in ("length", "volume", "p_u")},
                "final": {k: b[k] for k in ("length", "volume", "p_u")},
                "length_change": b["length"] / a["length"],
                "volume_change": b["volume"] / a["volume"],
            }
        )
    return {
        "scenario": SCENARIO,
        "parameters": spec.parameters(),
        "materials": {
            kind: dataclasses.asdict(m) for kind, m in zip(("loops", "no loops"), spec.materials)
        },
        "equilibria": setup.equilibria,
        "sections": sections,
        "length_change_loops": _kind_mean(sections, "length_change", True),
        "length_change_plain": _kind_mean(sections, "length_change", False),
        "volume_change_loops": _kind_mean(sections, "volume_change", True),
        "volume_change_plain": _kind_mean(sections, "volume_change", False),
        "length_ratio_final": _kind_mean(final, "length", True)
        / _kind_mean(final, "length", False),
        "length_ratio_initial": (
            _kind_mean(initial, "length", True) / _kind_mean(initial, "length", False)
        ),
        "at_rest": all(r.at_rest for r in outcome.records),
    } | run_statistics(outcome, spec.tau0_seconds)


def _kind_field(setup: PatternSetup) -> np.ndarray:
    """1 for elements of loop sections, 0 otherwise, shape (Nx, Ny, Nz)."""
    return (np.asarray(setup.gel.fields.l) > 0).astype(float)


def write_shapes_figure(setup: PatternSetup, outcome: RunOutcome, path: Path) -> Path:
    """``pattern_3d.png``: initial and final shape by region kind (top) and by p_U (bottom)."""
    spec = setup.spec
    mask = np.asarray(setup.gel.element_mask)
    start = _frame_at(outcome.series_path, outcome.records[0].t_end)
    end = _frame_at(outcome.series_path, outcome.records[-1].t_end)
    states = (
        (f"equilibrated at {spec.t0_c:g} °C", start),
        (f"after cooling to {spec.t1_c:g} °C", end),
    )
    kinds = _kind_field(setup)
    by_kind = [Gel3DPanel(f.positions, mask, kinds, title) for title, f in states]
    by_pu = [
        Gel3DPanel(f.positions, mask, np.nan_to_num(f.element_fields["p_u"]), title)
        for title, f in states
    ]
    figures = [
        gel_3d_figure(
            by_kind,
            field_label="region",
            categories=KINDS,
            title="patterned gel (report Fig. 1): loops in alternate sections",
        ),
        gel_3d_figure(by_pu, field_label="$p_U$", vmin=0.0, vmax=1.0),
    ]
    return save_stacked(path, figures)


def section_history(spec: PatternSpec, series_path: Path) -> dict[str, np.ndarray]:
    """Mean section stretch along x (length / section_size x) per kind, for every frame.

    Returns
    -------
    dict
        ``time`` (tau0), ``loops`` and ``plain``: arrays (F,).
    """
    times, _ = read_times(series_path)
    loops, plain = [], []
    for k in range(len(times)):
        gel = read_frame(series_path, k).gels[0]
        fields = gel.element_fields
        measures = section_measures(spec, gel.positions, fields["volume"], fields["p_u"])
        loops.append(_kind_mean(measures, "length", True) / spec.section_size[0])
        plain.append(_kind_mean(measures, "length", False) / spec.section_size[0])
    return {"time": times, "loops": np.asarray(loops), "plain": np.asarray(plain)}


def run(
    spec: PatternSpec,
    run_dir: str | Path,
    numerics: Numerics = DEFAULT_NUMERICS,
    sinks: Sequence[Callable] = (),
    stop: Callable[[], bool] | None = None,
    resume: bool = False,
    overwrite: bool = False,
) -> dict[str, Any]:
    """Run the patterned gel in a run directory; write its figures and summary.

    Parameters
    ----------
    spec : PatternSpec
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
    write_shapes_figure(setup, outcome, outcome.run_dir / SHAPES_FIGURE)
    history = section_history(spec, outcome.series_path)
    eq = setup.equilibria
    plot_stretch_history(
        outcome.run_dir / SECTIONS_FIGURE,
        history["time"],
        {"sections with loops": history["loops"], "sections without loops": history["plain"]},
        references={
            f"free λ({spec.t1_c:g} °C), loops = {eq['loops']['T1']:.4f}": eq["loops"]["T1"],
            f"free λ({spec.t1_c:g} °C), no loops = {eq['no loops']['T1']:.4f}": (
                eq["no loops"]["T1"]
            ),
        },
        seconds_per_tau0=spec.tau0_seconds,
        colors={
            "sections with loops": LOOP_COLORS["loops"],
            "sections without loops": LOOP_COLORS["no loops"],
        },
        ylabel="section length / reference length",
        title=f"patterned gel, {spec.sections} sections, {spec.t0_c:g} → {spec.t1_c:g} °C",
    )
    summary = summarize(setup, outcome)
    return write_summary(outcome, summary, shapes=SHAPES_FIGURE, sections=SECTIONS_FIGURE)


# ---------------------------------------------------------------------------------------------
# The pattern kind of scenario files


class PatternScenario(ScenarioTable):
    """One pattern gel; summary: stretch of every section, loop vs plain sections."""

    kind: Literal["pattern"] = "pattern"

    def check(self, config: ScenarioConfig) -> None:
        """The [[gels]] checks, and: exactly one gel of kind 'pattern'."""
        super().check(config)
        rule(
            len(config.gels) == 1 and config.gels[0].kind == "pattern",
            "scenario.kind = 'pattern' needs exactly one gel of kind 'pattern'",
        )


def file_metrics(config: ScenarioConfig, built: Built, data: RunData) -> dict[str, Any]:
    """Final stretch of every section, and the mean of the loop sections over that of the
    plain ones (the headline ``stretch_ratio_loops_plain``)."""
    gel = built.world.gels[0]
    final = region_stretch(built.world, data.frames[-1])
    loops = {name: m.has_loops for name, m in zip(gel.region_names, gel.materials, strict=True)}
    mean_loops = np.mean([v for k, v in final.items() if loops[k]])
    mean_plain = np.mean([v for k, v in final.items() if not loops[k]])
    return {
        "section_stretch": final,
        "section_has_loops": loops,
        "stretch_loops": float(mean_loops),
        "stretch_plain": float(mean_plain),
        "stretch_ratio_loops_plain": float(mean_loops / mean_plain),
    }


PLUGIN = ScenarioPlugin(
    table=PatternScenario,
    headline="stretch_ratio_loops_plain",
    build=build_gels,
    summarize=file_metrics,
    figures=lambda config, built, data, summary: stretch_figure(config, built, data),
)
