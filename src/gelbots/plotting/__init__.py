"""Matplotlib figures and animations (Agg backend). Never imported by physics or the engine."""

import matplotlib

matplotlib.use("Agg")
