"""Batched LAPACK calls that never wait on the CPU pool they run on.

jaxlib 0.10's LAPACK kernels (``jaxlib/cpu/lapack_kernels.cc``, ``ParallelBatchMap``, added in jax
commit bfd9e1f, first released in 0.10.0) split a batch whose flop estimate reaches
:data:`INLINE_WORK` into chunks, schedule the chunks on XLA's intra-op pool and block on an
``absl::BlockingCounter`` without running a chunk themselves. XLA's thunk executor runs independent
thunks concurrently on that same pool, so when every pool thread is inside such a kernel, every
thread waits for chunks that no thread is free to run: the process hangs with all threads in
``futex_do_wait`` (the hang seen in :func:`jaxdelay.norm_design` and :func:`jaxdelay.delay_margin`
with the default pool of one thread per core). jax commit 8599924 ("Don't try to parallelize LAPACK
kernels in opensource builds", after 0.11.0) runs every batch inline again; jaxlib 0.9 fans out its
batched SVD of matrices from 8 × 8 the same way.

Below :data:`INLINE_WORK` the kernel runs the whole batch on the calling thread, so it can never wait.
On the CPU, :func:`call` therefore cuts a batch into sub-batches under that bound and runs them one
after another with :func:`jax.lax.map`; other platforms get the whole batch in one call
(:func:`jax.lax.platform_dependent`). Work that a kernel would have spread over the pool runs on one
thread instead: the batched functions do not ask XLA for intra-op parallelism anyway (the program
switches it off, ``jaxdelay/_xla.py``), and jax's own change gives up the fan-out because OpenBLAS was
no faster with it. The bound holds per call: a user who ``vmap``s a batched function multiplies each
sub-batch by the outer batch size again (the functions are batched already; pass the stack instead).
"""
from __future__ import annotations

import contextlib
import math
import re

import jax
import jax.numpy as jnp
from jax.custom_batching import custom_vmap

from .. import _aot

#: jaxlib 0.10's ``kMinWorkPerTask``: a batch estimated below this many flops runs on the calling thread.
INLINE_WORK = 200_000
#: Route on the CPU (the default). ``jaxdelay bench --section lapack_routing`` switches it off, through
#: :func:`unrouted`, for its baseline; read when a function is traced.
ROUTE = True
#: jaxlib 0.9 fans its batched SVD out from this many matrix entries (``ShouldParallelizeSVD``).
SVD_FANOUT_ENTRIES = 64


def _flops(shape, cplx: bool) -> int:
    """An upper bound of jaxlib's flop estimate for one matrix of ``shape`` (m, n), any kernel.

    jaxlib's largest per-matrix estimate is 10·m·n·min(m, n) (real ``geev``, ``gesdd``), times 3 for
    complex triangular solves; the bound takes both.
    """
    m, n = shape[-2], shape[-1]
    return 10 * m * n * min(m, n) * (3 if cplx else 1)


def inline_batch(shape, cplx: bool = True, svd: bool = False) -> int:
    """The largest number of matrices of ``shape`` whose batched kernel runs inline on every jaxlib."""
    if svd and shape[-2] * shape[-1] >= SVD_FANOUT_ENTRIES:
        return 1
    return max(1, (INLINE_WORK - 1) // _flops(shape, cplx))


@contextlib.contextmanager
def unrouted():
    """Trace the batched LAPACK calls unrouted inside the block (the benchmark's baseline; it can hang).

    Every trace inside is fresh and nothing goes to or comes from the export cache (:func:`jaxdelay._aot.suspended`),
    so no program traced here is reused outside, nor a routed one inside.
    """
    global ROUTE
    old, ROUTE = ROUTE, False
    try:
        with _aot.suspended():
            yield
    finally:
        ROUTE = old


def _pieces(fn, xs, svd: bool):
    """``fn(*xs)`` on the whole batch, cut into sub-batches of :func:`inline_batch` on the CPU."""
    lead = jnp.broadcast_shapes(*(x.shape[:-2] for x in xs))
    count = math.prod(lead)
    cplx = any(jnp.iscomplexobj(x) for x in xs)
    size = min(inline_batch(x.shape, cplx, svd) for x in xs)
    if count <= size or not ROUTE:
        return fn(*xs)
    flat = tuple(jnp.broadcast_to(x, lead + x.shape[-2:]).reshape((count,) + x.shape[-2:]) for x in xs)

    def pieces(*stacks):
        return jax.lax.map(lambda t: fn(*t), stacks, batch_size=size)

    out = jax.lax.platform_dependent(*flat, cpu=pieces, default=fn)
    return jax.tree.map(lambda y: y.reshape(lead + y.shape[1:]), out)


def call(fn, *xs, svd: bool = False):
    """``fn(*xs)`` for stacks ``xs`` (..., m, n) with broadcastable batch dimensions, in sub-batches.

    ``fn`` is a batched LAPACK-backed function (``jnp.linalg.eigvals``, ``solve``, …) of the stacks,
    returning arrays or a tuple of arrays whose leading axes are the batch. On the CPU it is called on
    sub-batches of :func:`inline_batch` matrices; elsewhere on the whole batch. Under ``jax.vmap``
    the mapped axis joins the batch before it is cut (a ``custom_vmap`` rule), so code written for one
    system and vmapped over many is routed on the whole stack. Differentiable (forward and reverse).
    """
    @custom_vmap
    def routed(*args):
        return _pieces(fn, args, svd)

    @routed.def_vmap
    def _rule(axis_size, in_batched, *args):
        # the mapped axis in front, the per-system batch dimensions right-aligned as broadcasting has them
        inner = [a.shape[1:] if b else a.shape for a, b in zip(args, in_batched)]
        rank = max(len(s) for s in inner)
        args = [a.reshape((a.shape[0] if b else 1,) + (1,) * (rank - len(s)) + s)
                for a, b, s in zip(args, in_batched, inner)]
        out = call(fn, *args, svd=svd)          # routed again, so that an outer vmap folds in too
        return out, jax.tree.map(lambda _: True, out)

    # custom_vmap has no linearisation rule: derivatives are taken of the routed pieces instead
    @jax.custom_jvp
    def differentiable(*args):
        return routed(*args)

    @differentiable.defjvp
    def _jvp(primals, tangents):
        return jax.jvp(lambda *a: _pieces(fn, a, svd), primals, tangents)

    return differentiable(*xs)


# Derivatives. ``call``'s own rule differentiates the pieces of the vmapped slice it sees, so under
# ``vmap(grad(·))`` (the norm design's objective) it would hand LAPACK the whole batch again. The rules
# below instead take every factorisation on the primal side, through ``call`` (routed), and write the
# tangent with matrix products only: linear, transposable, no LAPACK call on the tangent side.

def _diag_congruence(L, dA, R):
    """The diagonals of L dA R over a stack (first-order perturbation of eigen/singular values)."""
    return jnp.einsum("...ij,...jk,...ki->...i", L, dA, R)


@jax.custom_jvp
def eigvals(A):
    """``jnp.linalg.eigvals`` of a stack (..., n, n), routed by :func:`call`.

    Differentiable at simple eigenvalues: dλ = diag(V⁻¹ dA V).
    """
    return call(jnp.linalg.eigvals, A)


@eigvals.defjvp
def _eigvals_jvp(primals, tangents):
    (A,), (dA,) = primals, tangents
    w, V = call(jnp.linalg.eig, A)
    Vinv = call(jnp.linalg.inv, V)
    return w, _diag_congruence(Vinv, dA.astype(V.dtype), V)


def eig(A):
    """``jnp.linalg.eig`` of a stack, routed by :func:`call` (its derivative is jax's, not routed)."""
    return call(jnp.linalg.eig, A)


@jax.custom_jvp
def eigvalsh(A):
    """``jnp.linalg.eigvalsh`` of a Hermitian stack, routed by :func:`call`; dλ = diag(Vᴴ dA V)."""
    return call(jnp.linalg.eigvalsh, A)


@eigvalsh.defjvp
def _eigvalsh_jvp(primals, tangents):
    (A,), (dA,) = primals, tangents
    w, V = call(jnp.linalg.eigh, A)
    return w, _diag_congruence(jnp.conj(jnp.swapaxes(V, -1, -2)), dA, V).real.astype(w.dtype)


def solve(M, R):
    """``jnp.linalg.solve(M, R)`` for stacks M (..., n, n) and R (..., n, k), routed by :func:`call`.

    Differentiable: dX = M⁻¹ (dR − dM X), with M⁻¹ factored on the primal side. R may also be one
    vector (n,) (``jnp.linalg.solve``'s rule, as NumPy 2's).
    """
    if R.ndim == 1:
        return _solve(M, R[..., None])[..., 0]
    return _solve(M, R)


@jax.custom_jvp
def _solve(M, R):
    return call(jnp.linalg.solve, M, R)


@_solve.defjvp
def _solve_jvp(primals, tangents):
    (M, R), (dM, dR) = primals, tangents
    X = call(jnp.linalg.solve, M, R)
    Minv = call(jnp.linalg.inv, M)
    return X, Minv @ (dR - dM @ X).astype(X.dtype)


@jax.custom_jvp
def _singular_values(M):
    return call(lambda X: jnp.linalg.svd(X, compute_uv=False), M, svd=True)


@_singular_values.defjvp
def _singular_values_jvp(primals, tangents):
    (M,), (dM,) = primals, tangents
    U, S, Vh = call(lambda X: jnp.linalg.svd(X, full_matrices=False), M, svd=True)
    dS = _diag_congruence(jnp.conj(jnp.swapaxes(U, -1, -2)), dM, jnp.conj(jnp.swapaxes(Vh, -1, -2)))
    return S, dS.real.astype(S.dtype)


def svd(M, compute_uv: bool = True):
    """``jnp.linalg.svd`` of a stack, routed by :func:`call` (sub-batches of one from 8 × 8).

    The singular values alone (``compute_uv=False``) are differentiable at simple singular values
    (dσ = Re diag(Uᴴ dM V)); the full factorisation's derivative is jax's, not routed.
    """
    if not compute_uv:
        return _singular_values(M)
    return call(jnp.linalg.svd, M, svd=True)


def custom_call_batches(lowered_text: str) -> list[tuple[str, tuple[int, ...]]]:
    """The LAPACK custom calls of a lowered module's text, each as (target, first operand's shape).

    For tests and diagnostics: a routed function shows only calls of at most :func:`inline_batch`
    matrices.
    """
    found = []
    for m in re.finditer(r"custom_call @(lapack_\w+)\(.*\} : \(tensor<([0-9x]+)x[a-z]", lowered_text):
        found.append((m.group(1), tuple(int(d) for d in m.group(2).split("x"))))
    return found


__all__ = ["INLINE_WORK", "ROUTE", "SVD_FANOUT_ENTRIES", "unrouted", "call", "custom_call_batches", "eig", "eigvals", "eigvalsh",
           "inline_batch", "solve", "svd"]
