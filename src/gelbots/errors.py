"""Typed errors. The CLI prints their message on one line and exits with code 2."""


class GelbotsInputError(ValueError):
    """Bad user input: the message names the offending parameter and the allowed range."""


class SimulationError(RuntimeError):
    """A numerical failure during a run (NaN, inverted element, phi >= 0.99, ...)."""
