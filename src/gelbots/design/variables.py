"""The design variables of a gel bot and their mapping to scenario overrides (one place).

A design variable is a named, bounded knob of the three-block bot of
:mod:`gelbots.scenarios.gelbot` (docs/design.md lists them): a block size (an integer number of
elements along one axis), whether a block holds loops and which of its slabs (binary: the
arrangement of loops), the
loop length l, the gel's φ0 and c0 (of all blocks or of one), the plate gap (through the gap
rule's fraction f), the cold and hot temperatures, the step times of the gait (a fixed
duration, or the cap of an until-rest step: of every step, or of one named step such as
"cool M") with its rest tolerance, and the gait itself: the order of its six events (an index
into the orders that keep hold of the plates) and which events are done together. :func:`trial_overrides` turns a trial's values into
``key.path=value`` overrides of the scenario file (those of ``--set``), so that every
evaluation is an ordinary scenario run and the best design an ordinary scenario file.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal

from gelbots import config
from gelbots.protocol import (
    WALKING_STEP_NAMES,
    joined_sequence,
    sequence_parts,
    walking_orders,
)

#: Variable kinds: an integer in [low, high], a float in [low, high], a yes/no choice, or
#: one of a list of options (its index; no order among them).
Kind = Literal["int", "float", "binary", "choice"]
#: The scenario key of the gait's sequence of events (:func:`gelbots.protocol.check_sequence`).
SEQUENCE_KEY = "protocol.sequence"
#: Slabs along x of a block in the loop-pattern variables ``loops_<block>_<k>``.
SLABS = 4
#: The options of ``gait_order``: the valid orders of the six events, the report's first.
GAIT_ORDERS = walking_orders()


@dataclass(frozen=True)
class DesignVariable:
    """One knob of the bot.

    Attributes
    ----------
    name : str
        The name used in a design spec's ``[variables]`` table.
    kind : {"int", "float", "binary", "choice"}
    key : str
        The scenario key path it sets (docs/scenario-reference.md).
    description : str
        What it is, with its unit.
    index : int or None
        The component of a list-valued key (block sizes: 0 = x, 1 = y, 2 = z; a slab of a
        loop pattern).
    block : str or None
        A binary loop variable: the block that holds loops when it is true
        (``scenario.loop_blocks``).
    item : str or None
        The entry of a table-valued key (a step of ``protocol.step_times``, a block of
        ``scenario.block_phi0``).
    fallback : str or None
        With ``item``: the key whose value an absent entry takes (``protocol.step_time``).
    event : str or None
        A binary gait variable: the event of the walking sequence that is done together with
        the event before it when true (:data:`SEQUENCE_KEY`).
    choices : int
        The number of options of a "choice" variable (``gait_order``: :data:`GAIT_ORDERS`).
    log : bool
        Sampled on a log scale by default (rates, tolerances, densities).
    duration : bool
        A step duration of the gait (the speed objective needs one).
    """

    name: str
    kind: Kind
    key: str
    description: str
    index: int | None = None
    block: str | None = None
    item: str | None = None
    fallback: str | None = None
    event: str | None = None
    choices: int = 0
    log: bool = False
    duration: bool = False


def _sizes(prefix: str, key: str, block: str) -> list[DesignVariable]:
    return [
        DesignVariable(
            f"{prefix}_{axis}", "int", key, f"elements of {block} along {axis} (1 Δ0 each)", k
        )
        for k, axis in enumerate("xyz")
    ]


#: Every design variable, by name.
VARIABLES: Mapping[str, DesignVariable] = {
    v.name: v
    for v in (
        *_sizes("end", "scenario.end_size", "the end blocks L and R"),
        *_sizes("middle", "scenario.middle_size", "the middle block M"),
        *(
            DesignVariable(
                f"loops_{b}", "binary", "scenario.loop_blocks", f"block {b} holds loops", block=b
            )
            for b in ("L", "M", "R")
        ),
        *(
            DesignVariable(
                f"loops_{b}_{k + 1}",
                "binary",
                "scenario.loop_slabs",
                f"slab {k + 1} of {SLABS} along x of block {b} holds loops (with loops_{b})",
                index=k,
                item=b,
            )
            for b in ("L", "M", "R")
            for k in range(SLABS)
        ),
        DesignVariable("loop_length", "float", "scenario.loop_length", "Kuhn segments l per loop"),
        DesignVariable("phi0", "float", "scenario.phi0", "as-prepared polymer fraction φ0"),
        DesignVariable("c0", "float", "scenario.c0", "strand density c0 v0", log=True),
        *(
            DesignVariable(
                f"phi0_{b}",
                "float",
                "scenario.block_phi0",
                f"φ0 of block {b}",
                item=b,
                fallback="scenario.phi0",
            )
            for b in ("L", "M", "R")
        ),
        *(
            DesignVariable(
                f"c0_{b}",
                "float",
                "scenario.block_c0",
                f"c0 v0 of block {b}",
                item=b,
                fallback="scenario.c0",
                log=True,
            )
            for b in ("L", "M", "R")
        ),
        DesignVariable(
            "gap_fraction", "float", "scenario.gap_fraction", "f of the plate-gap rule, (0, 1)"
        ),
        DesignVariable("cold", "float", "protocol.cold", "swelling temperature, °C"),
        DesignVariable("hot", "float", "protocol.hot", "collapse temperature, °C"),
        DesignVariable(
            "step_time",
            "float",
            "protocol.step_time",
            "duration of every gait step (cap of an until-rest step), τ0",
            log=True,
            duration=True,
        ),
        *(
            DesignVariable(
                f"time_{step.replace(' ', '_')}",
                "float",
                "protocol.step_times",
                f"duration of the gait's {step!r} steps (cap of an until-rest one), τ0",
                item=step,
                fallback="protocol.step_time",
                log=True,
                duration=True,
            )
            for step in WALKING_STEP_NAMES
        ),
        DesignVariable(
            "speed_tol", "float", "protocol.speed_tol", "rest tolerance, Δ0/τ0", log=True
        ),
        DesignVariable(
            "gait_order",
            "choice",
            SEQUENCE_KEY,
            f"order of the gait's six events: index into the {len(GAIT_ORDERS)} orders that "
            "keep hold of the plates (0 = the report's)",
            choices=len(GAIT_ORDERS),
        ),
        *(
            DesignVariable(
                f"join_{event.replace(' ', '_')}",
                "binary",
                SEQUENCE_KEY,
                f"{event!r} is done together with the event before it (one step)",
                event=event,
            )
            for event in WALKING_STEP_NAMES
        ),
    )
}


def lookup(data: Mapping[str, Any], key: str) -> Any:
    """The value at a dotted key path of nested tables (KeyError when absent)."""
    node: Any = data
    for part in key.split("."):
        node = node[part]
    return node


def _set_value(current: Any, variable: DesignVariable, value: Any) -> Any:
    if variable.key == SEQUENCE_KEY:
        order, joined = sequence_parts(current)
        if variable.event is None:
            order = GAIT_ORDERS[int(value)]
        else:
            joined = joined - {variable.event} | ({variable.event} if value else set())
        return joined_sequence(order, joined)
    if variable.key == "scenario.loop_slabs":
        pattern = list(current.get(variable.item, [True] * SLABS))
        pattern[variable.index] = bool(value)
        return {**current, variable.item: pattern}
    if variable.index is not None:
        current = list(current)
        current[variable.index] = int(value)
        return current
    if variable.block is not None:
        blocks = set(current) - {variable.block} | ({variable.block} if value else set())
        return [b for b in ("L", "M", "R") if b in blocks]
    if variable.item is not None:
        return {**current, variable.item: float(value)}
    return int(value) if variable.kind == "int" else float(value)


def trial_values(names: Sequence[str], base: Mapping[str, Any]) -> dict[str, Any]:
    """The base scenario's value of every named variable (its baseline trial).

    Parameters
    ----------
    names : sequence of str
        Names of :data:`VARIABLES`.
    base : mapping
        The resolved base scenario as data (:func:`gelbots.scenarios.registry.config_dict`).
    """
    values = {}
    for name in names:
        variable = VARIABLES[name]
        current = lookup(base, variable.key)
        if variable.key == "scenario.loop_slabs":
            values[name] = current.get(variable.item, [True] * SLABS)[variable.index]
        elif variable.index is not None:
            values[name] = int(current[variable.index])
        elif variable.block is not None:
            values[name] = variable.block in current
        elif variable.key == SEQUENCE_KEY:
            order, joined = sequence_parts(current)
            if variable.event is not None:
                values[name] = variable.event in joined
            else:  # None: an order done together only (not one of GAIT_ORDERS)
                values[name] = GAIT_ORDERS.index(order) if order in GAIT_ORDERS else None
        elif variable.item is not None:
            values[name] = current.get(variable.item, lookup(base, variable.fallback))
        else:
            values[name] = current
    return values


def trial_overrides(values: Mapping[str, Any], base: Mapping[str, Any]) -> list[str]:
    """``key.path=value`` overrides (``--set`` syntax) that give a scenario the values.

    Variables of one list-valued key (block sizes, the loop pattern) are merged into one
    override of the whole list, starting from the base scenario's list.

    Parameters
    ----------
    values : mapping of str to value
        Variable name -> value (ints for "int" and "choice", bools for "binary").
    base : mapping
        The resolved base scenario as data (:func:`gelbots.scenarios.registry.config_dict`).

    Returns
    -------
    list of str
        One override per key path, in the order of first appearance.
    """
    merged: dict[str, Any] = {}
    for name, value in values.items():
        variable = VARIABLES[name]
        current = merged.get(variable.key, copy.deepcopy(lookup(base, variable.key)))
        merged[variable.key] = _set_value(current, variable, value)
    return [f"{key}={config.toml_value(value)}" for key, value in merged.items()]


__all__ = [
    "GAIT_ORDERS",
    "SEQUENCE_KEY",
    "SLABS",
    "VARIABLES",
    "DesignVariable",
    "lookup",
    "trial_overrides",
    "trial_values",
]
