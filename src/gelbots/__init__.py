"""gelbots: thermo-responsive polymer gels with force-sensitive loops, and the gel bots made of them.

Importing the package switches JAX to 64-bit floats: every physics function works in float64.
"""

import jax

jax.config.update("jax_enable_x64", True)

__version__ = "0.1.0"
