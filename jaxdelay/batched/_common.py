"""Small helpers shared by the batched functions: dtypes and broadcasting of leading batch axes."""
from __future__ import annotations

import jax.numpy as jnp
import numpy as np


def float_dtype(*xs):
    """The floating dtype the inputs promote to (float32 unless x64 is on and an input is float64)."""
    dt = jnp.result_type(*[jnp.asarray(x).dtype for x in xs], jnp.float32)
    if not jnp.issubdtype(dt, jnp.floating):
        dt = jnp.float32
    return jnp.dtype(dt)


def complex_dtype(fdtype):
    return jnp.complex128 if jnp.dtype(fdtype) == jnp.float64 else jnp.complex64


def batch_shape(*pairs):
    """Broadcast the leading (batch) shapes of ``(array, core_ndim)`` pairs."""
    shapes = [tuple(np.shape(a))[: max(np.ndim(a) - k, 0)] for a, k in pairs]
    return tuple(np.broadcast_shapes(*shapes))


def broadcast_batch(x, batch, core_ndim, dtype=None):
    x = jnp.asarray(x, dtype=dtype)
    core = x.shape[x.ndim - core_ndim:] if core_ndim else ()
    return jnp.broadcast_to(x, tuple(batch) + tuple(core))
