"""The scenario kinds, the whole scenario file (:class:`ScenarioConfig`), loading, building,
summaries and figures by kind.

Every scenario kind is a module of :mod:`gelbots.scenarios` with a ``PLUGIN``
(:class:`~gelbots.scenarios.base.ScenarioPlugin`); :data:`PLUGINS` lists them. Adding a kind =
one module (its ``[scenario]`` table, a subclass of
:class:`~gelbots.scenarios.base.ScenarioTable`, and its builder, metrics, headline and figures)
and one entry here; nothing else names a kind.

Loading (:func:`load_scenario`) turns every problem (missing file, TOML syntax, bad override,
failed validation) into one :class:`~gelbots.errors.GelbotsInputError` line naming the file,
the key path and the rule; :func:`build` makes the library objects; :func:`summarize` and
:func:`write_figures` give a finished run's summary.json content and figures. Units: lengths
in Δ0, times in τ0, temperatures in °C.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import Field, ValidationError, model_validator

from gelbots import config
from gelbots.config import (
    BoundaryConfig,
    ChemistryConfig,
    GelConfig,
    LightConfig,
    MaterialConfig,
    ModelChoices,
    Name,
    NumericsConfig,
    OutputsConfig,
    PlatesConfig,
    ProtocolConfig,
    RepulsionConfig,
    StepsProtocol,
    StrictModel,
    TemperatureFieldConfig,
    WalkingProtocol,
    rule,
)
from gelbots.errors import GelbotsInputError
from gelbots.memory import memory_problem
from gelbots.run.loop import cap_warnings
from gelbots.scenarios import custom, free_swelling, gelbot, light, pattern, swarm
from gelbots.scenarios.base import (
    Built,
    RunData,
    ScenarioPlugin,
    anchor_field_files,
    apply_boundaries,
    apply_chemistry,
    apply_light,
    apply_temperature_fields,
    check_boundaries,
    check_chemistry,
    check_light,
    chemistry_metrics,
    read_series,
    region_stretch,
)

#: Every scenario kind by name; the first is the default of ``[scenario] kind``.
PLUGINS: dict[str, ScenarioPlugin] = {
    p.kind: p
    for p in (
        custom.PLUGIN,
        free_swelling.PLUGIN,
        pattern.PLUGIN,
        gelbot.PLUGIN,
        light.PHOTOMASK,
        light.RASTER,
        swarm.PLUGIN,
    )
}

ScenarioKind = config.tagged_union(
    {kind: p.table for kind, p in PLUGINS.items()}, "kind", next(iter(PLUGINS))
)


class ScenarioConfig(StrictModel):
    """A whole simulation: materials, gels, boundaries, plates, protocol, numerics, outputs."""

    title: str = Field("gelbots run", description="Label of the run.")
    scenario: ScenarioKind = Field(
        custom.CustomScenario(), description="Scenario kind and its settings."
    )
    model: ModelChoices = Field(ModelChoices(), description="Shared chain-model choices.")
    materials: dict[Name, MaterialConfig] = Field(
        {"default": MaterialConfig()}, description="Named materials."
    )
    gels: list[GelConfig] = Field([], description="The gels (not with scenario gelbot).")
    boundaries: list[BoundaryConfig] = Field(
        [], description="Clamps, walls, tractions and forces on gel faces."
    )
    temperature_fields: list[TemperatureFieldConfig] = Field(
        [], description="Spatial temperature fields added to the region temperatures."
    )
    light: LightConfig | None = Field(None, description="Light on SP photo-gels; unset = dark.")
    chemistry: ChemistryConfig | None = Field(
        None, description="Solution box with reagent, reaction heat, signal; unset = none."
    )
    plates: PlatesConfig | None = Field(None, description="Plates; unset = none.")
    repulsion: RepulsionConfig = Field(RepulsionConfig(), description="Gel-gel repulsion.")
    protocol: ProtocolConfig | None = Field(
        None, description="Temperature protocol (required; gelbot default: walking gait)."
    )
    numerics: NumericsConfig = Field(NumericsConfig(), description="Time stepping.")
    outputs: OutputsConfig = Field(OutputsConfig(), description="Run outputs.")

    @model_validator(mode="after")
    def _cross_checks(self) -> ScenarioConfig:
        # first: no other check may build a list as long as a gel too large to allocate
        problem = memory_problem(
            self.scenario.gel_grids(self), implicit=self.numerics.integrator != "explicit"
        )
        rule(problem is None, f"gels: {problem}")
        self.scenario.check(self)
        self._check_regions()
        check_light(self)
        check_chemistry(self)
        check_boundaries(self)
        return self

    def _check_regions(self) -> None:
        regions = self.region_names()
        for path, region in self.scenario.protocol_regions(self):
            rule(
                region in regions,
                f"{path}: unknown region {region!r}; regions are "
                + ", ".join(repr(r) for r in regions),
            )

    def region_names(self) -> list[str]:
        """World regions, in world order."""
        return self.scenario.region_names(self)

    def resolved_protocol(self) -> StepsProtocol | WalkingProtocol:
        """The protocol, or the kind's default (the gelbot's walking gait)."""
        return self.protocol if self.protocol is not None else self.scenario.default_protocol()

    def resolved(self) -> ScenarioConfig:
        """A copy with every default filled in (the protocol and the kind's tables)."""
        changes = {"protocol": self.resolved_protocol(), **self.scenario.resolved_changes(self)}
        return self.model_copy(update=changes)


#: summary.json ``status`` of a finished run whose until-rest steps all came to rest, and of
#: one where some step ran to its cap (its result is not converged; see ``warnings``).
COMPLETE = "complete"
NOT_CONVERGED = "not converged"
FINISHED = (COMPLETE, NOT_CONVERGED)


def plugin(kind: str) -> ScenarioPlugin:
    """The plug-in of a scenario kind (a validated file's ``scenario.kind``)."""
    return PLUGINS[kind]


def validate_data(data: dict, source: str) -> ScenarioConfig:
    """Validate raw scenario data; errors become one GelbotsInputError line naming ``source``."""
    try:
        return ScenarioConfig.model_validate(data)
    except ValidationError as error:
        raise GelbotsInputError(f"{source}: {config.validation_message(error)}") from None


def load_scenario(path: str | Path, overrides: Sequence[str] = ()) -> ScenarioConfig:
    """Read, override and validate a scenario file.

    Parameters
    ----------
    path : path-like
        The TOML file.
    overrides : sequence of str
        ``key.path=value`` items (CLI ``--set``), applied in order.

    Returns
    -------
    ScenarioConfig
        Validated, with defaults resolved (:meth:`ScenarioConfig.resolved`).

    Raises
    ------
    GelbotsInputError
        One line: ``<file>: <key.path>: <rule> (got <input>)``.
    """
    data = anchor_field_files(config.read_toml(path), Path(path).parent)
    for text in overrides:
        try:
            config.apply_override(data, text)
        except GelbotsInputError as error:
            raise GelbotsInputError(f"{path}: {error}") from None
    return validate_data(data, str(path)).resolved()


def config_dict(cfg: ScenarioConfig) -> dict:
    """JSON/TOML-ready dict of a configuration (unset optional keys, and the tables the kind
    generates, left out)."""
    return cfg.model_dump(mode="json", exclude_none=True, exclude=cfg.scenario.generated_tables)


def build(cfg: ScenarioConfig) -> Built:
    """Build the world, initial state, protocol and numerics of a validated scenario.

    Parameters
    ----------
    cfg : ScenarioConfig
        From :func:`load_scenario` (defaults resolved).

    Returns
    -------
    Built
        The kind's world with the file's [[boundaries]] applied.

    Raises
    ------
    GelbotsInputError
        On a problem only the library builders detect (overlapping blocks, mixed models).
    StepFailure
        If the initial configuration is invalid.
    """
    from gelbots import engine

    protocol = cfg.scenario.protocol(cfg)
    parts = plugin(cfg.scenario.kind).build(cfg, protocol)
    world = apply_temperature_fields(
        apply_boundaries(parts.world, cfg.boundaries), cfg.temperature_fields
    )
    world = apply_light(world, cfg.light)
    world = apply_chemistry(world, cfg.chemistry, parts.positions)
    numerics = cfg.numerics.to_numerics()
    state = engine.init_state(world, numerics, positions=parts.positions)
    return Built(world, state, protocol, numerics, cfg.outputs, parts.plates, parts.info)


def run_data(outcome) -> RunData:
    """What the summary and figure hooks read of a finished run.

    Parameters
    ----------
    outcome : gelbots.run.directory.RunOutcome
        Its records give the steps as run.
    """
    times, frames = read_series(outcome.series_path)
    steps = [record.interval() for record in outcome.records]
    return RunData(times, frames, steps, outcome.run_dir)


def summarize(cfg: ScenarioConfig, built: Built, data: RunData, outcome) -> dict[str, Any]:
    """The summary.json content: run statistics, the steps as run (``protocol_steps``, with
    ``at_rest``, ``reached_cap``, ``end_speed``), per-region stretch, the kind's metrics and
    its headline (``headline_metric``, ``headline``).

    ``status`` is :data:`COMPLETE` when every until-rest step met its rest criterion and
    :data:`NOT_CONVERGED` when one ran to its cap; ``warnings`` holds one line for each such
    step and those of the kind's metrics (its ``warnings`` key, e.g. anchor slip)."""
    final = region_stretch(built.world, data.frames[-1])
    state = outcome.state
    kind = plugin(cfg.scenario.kind)
    warnings = cap_warnings(outcome.records)
    summary = {
        "title": cfg.title,
        "scenario": cfg.scenario.kind,
        "status": NOT_CONVERGED if warnings else COMPLETE,
        "warnings": warnings,
        "t_final": float(state.t),
        "accepted_steps": int(state.steps),
        "rejected_steps": int(state.rejections),
        "n_frames": len(data.times),
        "region_stretch": final,
        "mean_stretch": float(np.mean(list(final.values()))),
        "protocol_steps": [record.to_dict() for record in outcome.records],
        "resumed_from": outcome.resumed_from,
    }
    summary.update(chemistry_metrics(cfg, built, data))
    metrics = kind.summarize(cfg, built, data)
    summary["warnings"] += metrics.pop("warnings", [])
    summary.update(metrics)
    summary["headline_metric"] = kind.headline_of(cfg)
    summary["headline"] = summary[summary["headline_metric"]]
    return summary


def write_figures(cfg: ScenarioConfig, built: Built, data: RunData, summary: dict) -> list[Path]:
    """The kind's figures (``walk.png`` for a gel bot, ``stretch.png`` otherwise)."""
    return plugin(cfg.scenario.kind).figures(cfg, built, data, summary)


__all__ = [
    "COMPLETE",
    "FINISHED",
    "NOT_CONVERGED",
    "PLUGINS",
    "ScenarioConfig",
    "ScenarioKind",
    "build",
    "config_dict",
    "load_scenario",
    "plugin",
    "run_data",
    "summarize",
    "validate_data",
    "write_figures",
]
