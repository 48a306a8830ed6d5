"""The design spec: a TOML file naming the base bot, the objective, the variables and the budget.

::

    base = "gelbot_loops.toml"          # scenario file (relative to this file) or inline [base]
    set = ["protocol.cycles=2"]         # overrides of every evaluation (and of best.toml)
    objective = "stride"                # "stride" (Δ0 per cycle), "speed" (µm/h) or both
    sampler = "tpe"                     # or "cmaes"
    seed = 0
    workers = 1

    [budget]
    evaluations = 50                    # finished evaluations, > 0
    wall_time = 1800                    # s, optional

    [constraints]
    volume_tolerance = 0.1              # total gel volume within ±10 % of the base bot's
    max_slip = 0.1                      # Δ0: largest slide of an anchored end block in a step
    max_stretch = 2.5                   # largest element stretch (against the as-prepared gel)
    plates_held = true                  # the bot never lets go of the plates

    [variables]
    middle_x = { low = 8, high = 20 }   # integers for block sizes
    loops_L = {}                        # binary: block L holds loops or not
    loop_length = { low = 1, high = 8 }

Everything is validated when the file is read (:func:`load_design`): an unknown variable,
empty or inverted bounds, bounds the scenario rejects, a budget <= 0 or an objective that needs
a missing variable (speed needs a step duration) is one :class:`~gelbots.errors.GelbotsInputError`
line naming the key.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from pydantic import Field, ValidationError, model_validator

from gelbots import config
from gelbots.design.variables import VARIABLES, trial_overrides
from gelbots.errors import GelbotsInputError, did_you_mean
from gelbots.scenarios import registry
from gelbots.sweep import base_data, resolved_scenario

Objective = Literal["stride", "speed"]
#: Units of the objectives (stride per cycle in Δ0, speed in µm per hour of simulated time).
OBJECTIVE_UNITS = {"stride": "Δ0/cycle", "speed": "µm/h"}


class Bounds(config.StrictModel):
    """Bounds of one variable (none for a binary one); ``log`` overrides its default scale."""

    low: int | float | None = Field(None, description="Lower bound (inclusive).")
    high: int | float | None = Field(None, description="Upper bound (inclusive).")
    log: bool | None = Field(None, description="Sample on a log scale (default per variable).")


class Budget(config.StrictModel):
    """How much the study may spend."""

    evaluations: int = Field(gt=0, description="Finished evaluations in all, > 0.")
    wall_time: config.PositiveFloat | None = Field(
        None, description="Wall seconds of one `gelbots design` call; no new evaluation after."
    )


class Constraints(config.StrictModel):
    """Constraints of a feasible design; a design that breaks one is scored infeasible."""

    volume_tolerance: config.PositiveFloat | None = Field(
        None, description="Total gel volume within ±this fraction of the base bot's."
    )
    max_slip: config.PositiveFloat | None = Field(
        None, description="Largest slide of an anchored end block during a step, Δ0."
    )
    max_stretch: config.PositiveFloat | None = Field(
        None,
        description="Largest principal stretch of any element against the as-prepared lattice "
        "(at the series frames).",
    )
    plates_held: bool = Field(
        False,
        description="The bot touches both plates in every series frame from the first cycle on.",
    )
    converged: bool = Field(False, description="Every until-rest step must come to rest.")


class DesignSpec(config.StrictModel):
    """A design spec file (see the module docstring)."""

    base: str | dict[str, Any] = Field(
        description="Scenario file (relative to the spec) or an inline scenario table."
    )
    set: list[str] = Field([], description="key.path=value overrides of every evaluation.")
    objective: Objective | list[Objective] = Field("stride", description="What to maximise.")
    variables: dict[str, Bounds] = Field(description="Variable name -> bounds.")
    budget: Budget
    constraints: Constraints = Constraints()
    sampler: Literal["tpe", "cmaes"] = Field("tpe", description="Optuna sampler.")
    seed: int = Field(0, description="Seed of the sampler.")
    workers: int = Field(1, ge=1, description="Evaluations at once (local cluster workers).")
    storage: str | None = Field(
        None, description="Optuna RDB URL; default sqlite:///<out>/study.db."
    )
    baseline: bool = Field(True, description="Evaluate the base bot first (trial 0).")

    @model_validator(mode="after")
    def _check(self) -> DesignSpec:
        config.rule(bool(self.variables), "variables: give at least one design variable")
        for name, bounds in self.variables.items():
            config.rule(
                name in VARIABLES,
                f"variables.{name}: unknown variable{did_you_mean(name, VARIABLES)}; "
                f"known: {', '.join(VARIABLES)}",
            )
            _check_bounds(name, bounds)
        objectives = self.objectives()
        config.rule(len(set(objectives)) == len(objectives), "objective: names an objective twice")
        if "speed" in objectives:
            config.rule(
                any(VARIABLES[n].duration for n in self.variables),
                "objective 'speed' needs a step duration variable (variables.step_time or "
                "variables.time_cool_M, ...)",
            )
        config.rule(
            self.sampler != "cmaes" or len(objectives) == 1,
            "sampler 'cmaes' optimises one objective; use 'tpe' for stride and speed",
        )
        return self

    def objectives(self) -> tuple[Objective, ...]:
        """The objectives, the first one ranking the best design."""
        return (self.objective,) if isinstance(self.objective, str) else tuple(self.objective)


def _check_bounds(name: str, bounds: Bounds) -> None:
    variable = VARIABLES[name]
    where = f"variables.{name}"
    if variable.kind in ("binary", "choice"):
        config.rule(
            bounds.low is None and bounds.high is None and bounds.log is None,
            f"{where}: a {variable.kind} variable takes no bounds (write {name} = {{}})",
        )
        return
    config.rule(bounds.low is not None and bounds.high is not None, f"{where}: give low and high")
    if variable.kind == "int":
        config.rule(
            all(isinstance(b, int) for b in (bounds.low, bounds.high)),
            f"{where}: an integer variable needs integer bounds",
        )
    config.rule(bounds.low != bounds.high, f"{where}: empty bounds low = high = {bounds.low}")
    config.rule(
        bounds.low < bounds.high,
        f"{where}: inverted bounds low = {bounds.low} > high = {bounds.high}",
    )
    if bounds.log or (bounds.log is None and variable.log):
        config.rule(bounds.low > 0, f"{where}: a log-scale variable needs low > 0")


@dataclass(frozen=True)
class Design:
    """A loaded design spec: the validated spec, the base scenario data (with the spec's
    overrides applied) and its resolved form, and the output directory."""

    spec: DesignSpec
    source: str
    base: dict[str, Any]
    resolved: dict[str, Any]
    out: Path

    @property
    def names(self) -> tuple[str, ...]:
        """The variable names, in spec order."""
        return tuple(self.spec.variables)

    def log_scale(self, name: str) -> bool:
        """Whether a variable is sampled on a log scale."""
        log = self.spec.variables[name].log
        return VARIABLES[name].log if log is None else log

    def overrides(self, values: dict[str, Any]) -> list[str]:
        """The overrides of a trial (:func:`gelbots.design.variables.trial_overrides`)."""
        return trial_overrides(values, self.resolved)

    def scenario(self, values: dict[str, Any]) -> registry.ScenarioConfig:
        """The validated, resolved scenario of a trial."""
        return resolved_scenario(self.base, self.overrides(values), self.source)


def _evaluation_base(spec: DesignSpec, data: dict) -> dict:
    """The base data of every evaluation: the spec's overrides, and fixed-duration steps for
    the speed objective (its step times are design variables, not "until rest")."""
    data = copy.deepcopy(data)
    overrides = [
        *spec.set,
        *(["protocol.until_rest=false"] if "speed" in spec.objectives() else []),
    ]
    for text in overrides:
        config.apply_override(data, text)
    return data


def load_design(path: str | Path, out: str | Path | None = None) -> Design:
    """Read and validate a design spec file.

    Parameters
    ----------
    path : path-like
        The spec TOML.
    out : path-like, optional
        Study directory (default ``gelbots-out/<stem>``).

    Returns
    -------
    Design

    Raises
    ------
    GelbotsInputError
        One line naming the file and the problem.
    """
    path = Path(path)
    try:
        spec = DesignSpec.model_validate(config.read_toml(path))
    except ValidationError as error:
        raise GelbotsInputError(f"{path}: {config.validation_message(error)}") from None
    data, source = base_data(spec, path)
    try:
        base = _evaluation_base(spec, data)
        cfg = registry.validate_data(base, source).resolved()
    except GelbotsInputError as error:
        raise GelbotsInputError(f"{path}: base: {error}") from None
    if cfg.scenario.kind != "gelbot":
        raise GelbotsInputError(
            f"{path}: base: a design needs a scenario of kind 'gelbot' (got {cfg.scenario.kind!r})"
        )
    design = Design(
        spec, source, base, registry.config_dict(cfg), Path(out or Path("gelbots-out") / path.stem)
    )
    for name, bounds in spec.variables.items():  # each bound alone must be a valid scenario
        for side in ("low", "high"):
            value = getattr(bounds, side)
            if value is None:
                continue
            try:
                design.scenario({name: value})
            except GelbotsInputError as error:
                message = str(error).removeprefix(f"{source}: ")
                raise GelbotsInputError(
                    f"{path}: variables.{name}.{side} = {value}: {message}"
                ) from None
    return design


__all__ = [
    "OBJECTIVE_UNITS",
    "Bounds",
    "Budget",
    "Constraints",
    "Design",
    "DesignSpec",
    "load_design",
]
