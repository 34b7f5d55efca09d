"""Small helpers shared by the batched functions: dtypes and broadcasting of leading batch axes."""
from __future__ import annotations

import jax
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


CHUNK_BYTES = 2 ** 26   # work arrays per vectorised chunk (the budget of chunk_size)
CHUNK_MAX = 16384


def chunk_size(bytes_per_item: int, budget: int = CHUNK_BYTES) -> int:
    """Items per chunk so that about ``budget`` bytes of per-item work arrays are live at once."""
    return int(min(max(budget // max(int(bytes_per_item), 1), 64), CHUNK_MAX))


def chunked_map(fn, args, chunk: int):
    """``vmap(fn)(*args)`` over the leading axis, ``chunk`` items at a time (``lax.scan`` over chunks).

    Memory stays bounded by one chunk's work arrays. The batch is padded (with copies of its last
    item) to k equal chunks of at most ``chunk`` items, so one compiled body serves every chunk.
    """
    b = args[0].shape[0]
    if b <= chunk or b == 0:
        return jax.vmap(fn)(*args)
    k = -(-b // chunk)
    size = -(-b // k)
    pad = k * size - b
    padded = [jnp.concatenate([x, jnp.repeat(x[-1:], pad, axis=0)]) if pad else x for x in args]
    grouped = [x.reshape((k, size) + x.shape[1:]) for x in padded]
    out = jax.lax.map(lambda xs: jax.vmap(fn)(*xs), grouped)
    return jax.tree_util.tree_map(lambda y: y.reshape((k * size,) + y.shape[2:])[:b], out)


def frequency_grid(base, extra):
    """Sorted frequencies 0, ``base`` (k,) and ``extra`` (e,), every point distinct.

    ``extra`` holds the frequencies where a peak is expected (imaginary parts of roots, crossing
    frequencies): a conjugate pair gives the same frequency twice and a real root gives 0, which is
    on the grid already. Repeated points made exact ties at exactly the peaks that matter; extra
    points are therefore moved to 0.5·base[0] when not finite and positive, and the k-th is scaled
    by 1 + 1e-6·k so no two coincide.
    """
    dt = base.dtype
    extra = jnp.asarray(extra, dt)
    extra = jnp.where(jnp.isfinite(extra) & (extra > 0), extra, 0.5 * base[0])
    extra = extra * (1.0 + 1e-6 * jnp.arange(1, extra.shape[-1] + 1, dtype=dt))
    return jnp.sort(jnp.concatenate([jnp.zeros((1,), dt), base, extra]))


def local_maxima(v):
    """Where ``v`` (..., G) is ≥ both neighbours along its last axis (the ends compare with −∞).

    From the differences v[i+1] − v[i], each computed once and used for both of its points, so two
    equal neighbours cannot both fail the test. Comparing ``v`` with padded shifted copies of itself
    can: XLA fuses the copies and recomputes v at the shifted index, in another vector lane, and
    the recomputed value may differ in the last bit. On the CPU (jaxlib 0.10.2) that dropped the
    peak of a resonance whose frequency sat twice on the grid, for a few systems of a batch
    (the same system alone was right): :func:`hinf_norm_range` was up to 2× low on 5 of 1000
    4-state loops.
    """
    dv = jnp.diff(v, axis=-1)
    edge = jnp.ones(v.shape[:-1] + (1,), bool)
    return jnp.concatenate([edge, dv >= 0], axis=-1) & jnp.concatenate([dv <= 0, edge], axis=-1)
