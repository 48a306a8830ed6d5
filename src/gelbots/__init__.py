"""gelbots: thermo-responsive polymer gels with force-sensitive loops, and the gel bots made of them.

Importing the package switches JAX to 64-bit floats: every physics function works in float64.
JAX itself is not imported here (the command line's ``--help`` stays fast): before JAX is
imported the switch is its environment variable ``JAX_ENABLE_X64``, which JAX reads when it
loads; when JAX is already loaded its configuration is updated.
"""

import os
import sys

if "jax" in sys.modules:
    sys.modules["jax"].config.update("jax_enable_x64", True)
else:
    os.environ["JAX_ENABLE_X64"] = "1"

__version__ = "0.1.0"
