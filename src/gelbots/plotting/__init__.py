"""Matplotlib figures and animations (Agg backend). Never imported by physics or the engine."""

import logging

import matplotlib

matplotlib.use("Agg")
# matplotlib warns of every font family it falls back from (mathtext's STIX/Computer Modern
# names on machines without them) on stderr; the fall-back (DejaVu Sans) is what is drawn
logging.getLogger("matplotlib.font_manager").setLevel(logging.ERROR)
