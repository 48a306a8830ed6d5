"""Stimuli: named fields over the gels in time (temperature today; light and fuel plug in here).

See :mod:`gelbots.stimuli.base` for what a stimulus provides and how the engine turns the
world's stimuli into the environment of the physics; :mod:`~gelbots.stimuli.schedule` for
per-region tables in time, :mod:`~gelbots.stimuli.profiles` for spatial fields (gradient,
moving band or spot, arrays from files) and :mod:`~gelbots.stimuli.temperature` for the
temperature stimulus built from them.
"""

from gelbots.stimuli.base import ElementSite, Stimulus
from gelbots.stimuli.temperature import TEMPERATURE, Temperature, temperature_stimulus

__all__ = ["TEMPERATURE", "ElementSite", "Stimulus", "Temperature", "temperature_stimulus"]
