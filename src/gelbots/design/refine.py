"""Refine the best design of a study by projected gradient ascent on the differentiable gait.

The continuous variables that the differentiable path of :mod:`gelbots.design.gradient`
knows (the step durations ``time_<step>`` and the temperatures ``cold``, ``hot``) are moved
along the forward-mode gradient of the study's first objective: durations in log space (a
relative step, so short and long steps move alike), temperatures linearly, each step scaled so
that no variable moves by more than ``trust`` (relative for durations, × the bound range for
temperatures) and projected onto the spec's bounds. A step that does not improve the objective
on the path is halved (at most three times); then the refinement stops. The refined design is
written as ``refined.toml`` (a scenario like ``best.toml``); ``gelbots run refined.toml``
measures it on the run path (adaptive time step, docs/design.md reports both).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gelbots import config
from gelbots.design.results import best_scenario
from gelbots.design.spec import Design
from gelbots.design.variables import VARIABLES
from gelbots.io.atomic import atomic_write_text

REFINED_FILE = "refined.toml"
#: Most relative move of one variable per gradient step.
TRUST = 0.15


@dataclass(frozen=True)
class Refinement:
    """What :func:`refine` did.

    Attributes
    ----------
    names : tuple of str
        The refined variables.
    history : list of dict
        Per step: ``values`` (variables), ``objective`` (on the path), ``gradient``.
    path : pathlib.Path or None
        ``refined.toml`` (None when no variable could be refined).
    """

    names: tuple[str, ...]
    history: list
    path: Path | None


def refinable(design: Design) -> tuple[str, ...]:
    """The spec's variables that the differentiable path takes: ``time_*``, ``cold``, ``hot``."""
    return tuple(n for n in design.names if n in ("cold", "hot") or _step_duration(n))


def _step_duration(name: str) -> bool:
    """Whether a variable is the duration of named steps (``time_cool_M``, ...)."""
    return VARIABLES[name].key == "protocol.step_times"


def _project(design: Design, names, vector) -> np.ndarray:
    low = np.array([design.spec.variables[n].low for n in names], dtype=float)
    high = np.array([design.spec.variables[n].high for n in names], dtype=float)
    return np.clip(vector, low, high)


def refine(
    design: Design, row, steps: int = 3, dt: float = 4.0, trust: float = TRUST
) -> Refinement:
    """Projected gradient ascent from a study's best row (module docstring).

    Parameters
    ----------
    design : Design
    row : pandas.Series
        The best trial (:func:`gelbots.design.results.best_row`).
    steps : int
        Gradient steps.
    dt : float
        Fixed time step of the differentiable path, τ0.
    trust : float
        Most relative move of one variable per step.

    Returns
    -------
    Refinement
    """
    import jax.numpy as jnp

    from gelbots.design.gradient import directional, gait_path
    from gelbots.sweep import resolved_scenario

    names = refinable(design)
    if not names or steps < 1:
        return Refinement(names, [], None)
    objective = design.spec.objectives()[0]
    output = 0 if objective == "stride" else 1
    data = best_scenario(design, row)
    cfg = resolved_scenario(data, [], design.source)
    protocol = cfg.resolved_protocol()
    bot = cfg.scenario.design(protocol, cfg.plates, cfg.model.strand, cfg.light)
    path = gait_path(
        bot,
        protocol.step_times,
        protocol.step_time,
        cycles=protocol.cycles,
        dt=dt,
        equilibrate_time=protocol.equilibrate_time,
        sequence=protocol.sequence,
    )
    linearized = directional(path, names)
    durations = np.array([_step_duration(n) for n in names])
    span = np.array(
        [design.spec.variables[n].high - design.spec.variables[n].low for n in names], float
    )
    x = np.array([float(row[n]) for n in names])
    zero = jnp.zeros(len(names))

    def value(point) -> float:
        values, _ = linearized(jnp.asarray(point), zero)
        return math.nan if float(values[3]) else float(values[output])

    def gradient(point) -> np.ndarray:
        return np.array(
            [
                float(linearized(jnp.asarray(point), zero.at[k].set(1.0))[1][output])
                for k in range(len(names))
            ]
        )

    history, accepted = [], 0
    current = value(x)
    for _ in range(steps):
        g = gradient(x)
        history.append(
            {
                "values": dict(zip(names, x.tolist())),
                "objective": current,
                "gradient": dict(zip(names, g.tolist())),
            }
        )
        # the gradient in normalised coordinates: log T for durations, T / range for temperatures
        move = np.where(durations, g * x, g * span)
        largest = np.max(np.abs(move))
        if not largest > 0:
            break
        alpha = trust / largest
        for _ in range(4):
            step = alpha * move
            trial = np.where(durations, x * np.exp(step), x + step * span)
            trial = _project(design, names, trial)
            found = value(trial)
            if found > current:
                x, current, accepted = trial, found, accepted + 1
                break
            alpha *= 0.5
        else:
            break
    history.append({"values": dict(zip(names, x.tolist())), "objective": current, "gradient": None})
    refined = dict(row)
    refined.update(dict(zip(names, x.tolist())))
    target = design.out / REFINED_FILE
    header = (
        f"# Refined by {accepted} projected gradient step(s) from trial "
        f"{int(row['trial'])} of {design.source}: {objective} on the differentiable path "
        f"{history[0]['objective']:.6g} -> {current:.6g}.\n"
    )
    atomic_write_text(target, header + config.to_toml(best_scenario(design, refined)))
    return Refinement(names, history, target)


__all__ = ["REFINED_FILE", "TRUST", "Refinement", "refinable", "refine"]
