"""Bench section ``lapack_routing`` (issue 26): the batched functions with LAPACK routed in sub-batches.

jaxdelay/batched/lapack.py cuts every batched LAPACK call into sub-batches small enough that jaxlib's
kernel runs on the calling thread (jaxlib 0.10's kernels otherwise wait on the pool they run on, the
deadlock of the default pool). This section times spectral_abscissa, hinf_norm and delay_margin on K
random systems of order n, warm, routed against unrouted (:func:`jaxdelay.batched.lapack.unrouted`,
the code before the routing), in the same process; both are traced afresh (``jax.jit`` of a new
wrapper), so neither reads the other's compiled program. In the table ``jax`` is the routed time and
``loop`` the unrouted one, so ``loop/jax`` above 1 means the routing is faster; the note gives the
largest difference of the two results.
The unrouted baseline runs with the process's pool as it is: on a pool of one thread per core it can
hang (the deadlock), so run it with ``PJRT_NPROC=4`` when timing on 2 cores.
"""
from __future__ import annotations

import contextlib

import numpy as np

from .. import timed
from .batched_scale import systems

TITLE = "batched LAPACK routing (issue 26): routed vs unrouted batched functions"

NS = (2, 4, 8)


def _timed_jit(fn, args, route: bool):
    import jax
    from jaxdelay.batched import lapack

    f = jax.jit(lambda *a: fn(*a))            # a new wrapper: traced now, with or without the routing
    with contextlib.nullcontext() if route else lapack.unrouted():
        timed(f, *args)                       # compile
        return timed(f, *args, repeat=2)


def run(sizes, quick, count=None):
    import jax
    from jaxdelay.batched import delay_margin, hinf_norm, spectral_abscissa

    jax.config.update("jax_enable_x64", True)
    for n in NS:
        K = 2000 if not quick else 400
        if count is not None:
            K = min(K, count)
        A, Ah, B, C, D, h = systems(n, K)
        cases = [("spectral_abscissa", lambda a, b, c: spectral_abscissa(a, b, c), (A, Ah, h)),
                 ("hinf_norm", lambda *x: hinf_norm(*x), (A, Ah, B, C, D, h)),
                 ("delay_margin", lambda a, b: delay_margin(a, b), (A, Ah))]
        for name, fn, args in cases:
            t_r, out_r = _timed_jit(fn, args, True)
            t_u, out_u = _timed_jit(fn, args, False)
            o, r = np.asarray(out_r, dtype=float), np.asarray(out_u, dtype=float)
            fin = np.isfinite(o) & np.isfinite(r)
            diff = float(np.max(np.abs(o[fin] - r[fin]) / np.maximum(np.abs(r[fin]), 1.0))) if fin.any() else 0.0
            same = bool((np.isfinite(o) == np.isfinite(r)).all())
            yield dict(function=f"{name} n={n}", size=K, n=n, jax_s=t_r, compile_s=None, loop_s=t_u, numpy_s=None,
                       note="loop = unrouted; " + f"max |routed−unrouted|/max(1,|unrouted|) {diff:.1e}" + ("" if same else "; finiteness differs"))
