"""The scenario file reference (``docs/scenario-reference.md``), generated from the pydantic
models of :mod:`gelbots.config` and of every scenario kind of :mod:`gelbots.scenarios.registry`.

Regenerate the committed file with ``gelbots reference > docs/scenario-reference.md``.
"""

from __future__ import annotations

import types
from typing import Annotated, Any, Literal, Union, get_args, get_origin

from pydantic import BaseModel

from gelbots import config
from gelbots.scenarios import registry


def reference_sections() -> list[tuple[str, type[BaseModel]]]:
    """Models of the reference, with the TOML table each one describes (one per kind's
    ``[scenario]`` table, in registry order).

    Returns
    -------
    list of (str, pydantic model class)
    """
    kinds = [
        section
        for kind, p in registry.PLUGINS.items()
        for section in ((f"[scenario] kind = '{kind}'", p.table), *p.table.reference_tables)
    ]
    return [
        ("top level", registry.ScenarioConfig),
        *kinds,
        ("[model]", config.ModelChoices),
        ("[materials.<name>]", config.MaterialConfig),
        ("[[gels]] kind = 'box'", config.BoxGel),
        ("[[gels]] kind = 'blocks'", config.BlocksGel),
        ("[[gels.blocks]]", config.BlockSpec),
        ("[[gels]] kind = 'pattern'", config.PatternGel),
        ("[[boundaries]] kind = 'clamp'", config.ClampBoundary),
        ("[[boundaries]] kind = 'wall'", config.WallBoundary),
        ("[[boundaries]] kind = 'traction'", config.TractionBoundary),
        ("[[boundaries]] kind = 'force'", config.ForceBoundary),
        ("[[temperature_fields]] kind = 'gradient'", config.GradientField),
        ("[[temperature_fields]] kind = 'band'", config.BandField),
        ("[[temperature_fields]] kind = 'spot'", config.SpotField),
        ("[[temperature_fields]] kind = 'array'", config.ArrayField),
        ("[light]", config.LightConfig),
        ("[[light.sources]] kind = 'uniform'", config.UniformLight),
        ("[[light.sources]] kind = 'mask'", config.MaskLight),
        ("[[light.sources]] kind = 'band'", config.BandLight),
        ("[[light.sources]] kind = 'spot'", config.SpotLight),
        ("[[light.sources]] kind = 'regions'", config.RegionLight),
        ("[chemistry]", config.ChemistryConfig),
        ('[chemistry.faces."x-"] (any face)', config.ChemistryFace),
        ("[chemistry.signal]", config.SignalConfig),
        ("[plates]", config.PlatesConfig),
        ("[repulsion]", config.RepulsionConfig),
        ("[protocol] (explicit steps)", config.StepsProtocol),
        ("[[protocol.steps]], [[protocol.cycle]]", config.StepConfig),
        ("until_rest = { tol, cap }", config.UntilRest),
        ("[protocol] gait = 'walking'", config.WalkingProtocol),
        ("[numerics]", config.NumericsConfig),
        ("[numerics.implicit]", config.ImplicitConfig),
        ("[outputs]", config.OutputsConfig),
    ]


_CONSTRAINTS = (("gt", ">"), ("ge", ">="), ("lt", "<"), ("le", "<="))


def _constraint_text(info) -> str:
    rules = []
    for item in info.metadata:
        for attribute, symbol in _CONSTRAINTS:
            value = getattr(item, attribute, None)
            if value is not None:
                rules.append(f"{symbol} {value}")
    return ", ".join(rules)


def _default_text(info) -> str:
    if info.is_required():
        return "required"
    default = info.default
    if isinstance(default, BaseModel):
        return "(table defaults)"
    if default is None:
        return "unset"
    if isinstance(default, dict):
        return ", ".join(f"`{k}`" for k in default) + " (defaults)"
    return f"`{config.toml_value(default)}`"


def _describe(annotation: Any) -> str:
    """Readable type of an annotation: float, list of int, "a" or "b", BoxGel or ..."""
    origin, args = get_origin(annotation), get_args(annotation)
    if origin is Annotated:
        return _describe(args[0])
    if origin is Literal:
        return " or ".join(config.toml_value(a) for a in args)
    if origin in (Union, types.UnionType):
        return " or ".join(_describe(a) for a in args)
    if origin is list:
        return f"list of {_describe(args[0])}"
    if origin is dict:
        return f"table of {_describe(args[1])}"
    if annotation is type(None):
        return "unset"
    return getattr(annotation, "__name__", str(annotation))


def reference_markdown() -> str:
    """The scenario reference (``docs/scenario-reference.md``), generated from the models.

    Returns
    -------
    str
        Markdown: one table per model with every field, its type, default, allowed range
        and description.
    """
    lines = [
        "# Scenario file reference",
        "",
        "Generated from the pydantic models in `gelbots.config` and `gelbots.scenarios` by "
        "`gelbots reference` (`gelbots.scenarios.reference.reference_markdown()`); do not edit by "
        "hand. Units: lengths in undeformed element edges Δ0, times in τ0, temperatures in °C, "
        "stresses and tractions in kT/v0, forces in (kT/v0) Δ0². Unknown keys are errors.",
    ]
    for table, model in reference_sections():
        lines += ["", f"## {table}", "", (model.__doc__ or "").strip().splitlines()[0], ""]
        lines += ["| key | type | default | rule | description |", "|---|---|---|---|---|"]
        for name, info in model.model_fields.items():
            cells = (
                f"`{name}`",
                _describe(info.annotation).replace("|", "\\|"),
                _default_text(info).replace("|", "\\|"),
                _constraint_text(info),
                (info.description or "").replace("|", "\\|"),
            )
            lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"
