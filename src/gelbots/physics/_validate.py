"""Input checks shared by the physics modules (errors name the parameter and the rule)."""

from __future__ import annotations

from gelbots.errors import GelbotsInputError


def require(ok: bool, name: str, value, rule: str) -> None:
    """GelbotsInputError ``"<name> = <value> <rule>"`` unless ``ok``."""
    if not ok:
        raise GelbotsInputError(f"{name} = {value!r} {rule}")


def require_choice(name: str, value, allowed) -> None:
    """GelbotsInputError unless ``value`` is one of ``allowed``."""
    if value not in allowed:
        raise GelbotsInputError(f"{name} = {value!r} is not one of {', '.join(allowed)}")
