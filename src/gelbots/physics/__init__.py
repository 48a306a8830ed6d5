"""Pure physics functions (no state, no I/O). Each accepts numpy or JAX arrays and returns
the same kind: numpy in, numpy out (fast for root finding); JAX in, JAX out (jit/grad/vmap)."""
