"""Pick the array namespace (numpy or jax.numpy) that matches the inputs."""

import jax
import jax.numpy as jnp
import numpy as np


def array_namespace(*arrays):
    """Return ``jax.numpy`` if any argument is a JAX array or tracer, else ``numpy``."""
    for a in arrays:
        if isinstance(a, jax.Array):
            return jnp
    return np


def safe_where(xp, cond, x, safe_value):
    """``x`` where ``cond`` holds, else ``safe_value``.

    Used to feed each branch of a piecewise formula only values it is valid for, so that
    neither the value nor the autodiff derivative of the unused branch produces NaN.
    """
    return xp.where(cond, x, safe_value)
