"""Delay margin of ẋ = A x + A_h x(t − h): the crossing frequencies, then the crossing delays.

A root s = jω of det(sI − A − A_h e^{−sh}) = 0 means, with z = e^{−jωh} on the unit circle, that
A + zA_h has the eigenvalue jω and its conjugate A + z⁻¹A_h has −jω, so the Kronecker sum
(A + zA_h) ⊕ (A + z⁻¹A_h) is singular. Multiplied by z it is the quadratic matrix polynomial

    P(z) = z² (A_h ⊗ I) + z (A ⊕ A) + (I ⊗ A_h)          (size n²)

whose unit-modulus eigenvalues z contain every crossing (Chen, Gu and Nett 1995). Three steps make
it a small standard eigenproblem that works for singular A_h:

1. The Cayley map z = (t + 1)/(t − 1) sends the unit circle to the imaginary axis and z = 1 to
   t = ∞. The leading coefficient of (t − 1)² P becomes P(1) = (A + A_h) ⊕ (A + A_h), nonsingular
   whenever A + A_h is Hurwitz (the only case with a positive margin): no infinite eigenvalues,
   whatever the rank of A_h.
2. With the swap S: vec(X) ↦ vec(Xᵀ), the t-polynomial satisfies S Q(t) S = Q(−t). Splitting
   vectors into symmetric and antisymmetric parts and setting λ = t² turns it into a *linear*
   n²×n² pencil (instead of the 2n² companion form): eight times less eig work. The crossings are
   its real negative eigenvalues λ = −τ², z = (1 + jτ)/(jτ − 1).
3. The eigenvector is vec(V) with V = u wᵀ, u the eigenvector of jω of A + zA_h, so the Rayleigh
   quotient tr(V^H (A + zA_h) V)/tr(V^H V) gives jω. It also tells true crossings (real part 0)
   from the spurious pairs λ_i + conj(λ_j) = 0, i ≠ j, that make the Kronecker sum singular too.

The crossing delay is h = θ/ω with z = e^{−jθ}, θ ∈ (0, 2π); a few real Newton steps on
det(jωI − A − A_h e^{−jωh}) = 0 in (ω, h) polish it to machine precision and confirm it is a root
(a candidate whose polish does not settle is reported as unconfirmed). The margin is the smallest
crossing delay: the loop is stable for every constant delay in [0, margin) (a retarded equation's
roots move continuously with h and enter the right half-plane only through the imaginary axis).

From n = 8 to 11 (outside ``jit``) the pencil's eigenvalues are computed without vectors, and each
real negative one is checked by the n×n eigenvalues of A + zA_h instead of the Rayleigh quotient
(:func:`_candidates_vals`; more than ``VALS_CAP`` of them: the eigenvectors). From n = 12 (outside
``jit``) the crossings come first from a sweep of θ over the n×n eigenvalues of A + A_h e^{−jθ}
(:func:`_sweep_one`), and the pencil runs only for the systems the sweep cannot decide.

Reference: J. Chen, G. Gu, C. N. Nett, "A new method for computing delay margins for stability of
linear delay systems", Systems & Control Letters 26 (1995) 107–117 (the 2n² pencil and
h = min θ_k/ω_k); the Cayley map and the symmetric/antisymmetric reduction are this module's.
"""
from __future__ import annotations

from functools import lru_cache, partial

import jax
import jax.numpy as jnp
import numpy as np

from .._aot import cached
from ._common import (CHUNK_BYTES, CHUNK_MAX, batch_shape, broadcast_batch, chunk_size, chunked_map, complex_dtype,
                      float_dtype)
from ._linalg import solve as small_solve
from ._roots import _redo
from . import lapack

DEFAULT_NEWTON = 3
REAL_TOL = 1e-6        # |Im λ| ≤ this·|λ|: λ counts as real (a simple real λ comes out exactly real)
RAYLEIGH_TOL = 1e-4    # |Re ρ| ≤ this·|ρ|: the Rayleigh quotient is on the imaginary axis (not spurious)
SETTLED = 1e-9         # last Newton step relative to (ω, h): the polish converged
MOVED = 1e-3           # the polish may move (ω, h) by this much relative, not more (no jump to another crossing)
POLISH = 2             # crossing candidates polished: the smallest delays
VALS_MIN_N = 8         # from this n (outside jit/vmap, below SWEEP_MIN_N) the pencil's eigenvalues go without vectors
VALS_CAP = 8           # real negative eigenvalues of the pencil checked by an n×n eigenproblem each (more: vectors)
GEMM_MAX = 8           # up to this n the pencil is two GEMMs with basis()'s (n², n⁴) maps; above, gathers (O(n⁴))


@lru_cache(maxsize=None)
def _symmetric_basis(n: int) -> np.ndarray:
    """T = [T_s, T_a] of :func:`basis` alone (n², n²), without its (n², n⁴) maps."""
    cols = []
    for strict, sign in ((0, 1.0), (1, -1.0)):
        for k in range(n):
            for l in range(k + strict, n):
                e = np.zeros((n, n))
                e[k, l] += 1.0
                e[l, k] += sign
                cols.append(e.ravel() / np.linalg.norm(e))
    return np.array(cols).T


@lru_cache(maxsize=None)
def basis(n: int):
    """Orthonormal T = [T_s, T_a] (n², n²) of symmetric and antisymmetric n×n matrices (row-major
    vec; pairs (k, l ≥ k), then (k, l > k), in row order), and the linear maps

        C₊ : P ↦ Tᵀ (P ⊗ I + I ⊗ P) T,    C₋ : P ↦ Tᵀ (P ⊗ I − I ⊗ P) T

    as (n², n⁴) arrays, so that the projected pencil is two matrix products per system (a GEMM
    over the batch: no Kronecker products, gathers or transposes in the compiled code).
    """
    T = _symmetric_basis(n)
    I = np.eye(n)
    E = np.eye(n * n).reshape(n * n, n, n)                            # E_ki, flattened ki
    left = np.einsum("xki,jl->xkjil", E, I).reshape(n * n, n * n, n * n)    # E_ki ⊗ I
    right = np.einsum("xki,jl->xjkli", E, I).reshape(n * n, n * n, n * n)   # I ⊗ E_ki
    proj = lambda X: (T.T @ X @ T).reshape(n * n, -1)
    return T, proj(left + right), proj(left - right)


@lru_cache(maxsize=None)
def _basis_index(n: int):
    """The columns of :func:`basis`'s T as index pairs: T[:, a] = c1[a] e_{r1[a]} + c2[a] e_{r2[a]}."""
    r1, r2, c1, c2 = [], [], [], []
    for strict, sign in ((0, 1.0), (1, -1.0)):
        for k in range(n):
            for l in range(k + strict, n):
                nrm = 2.0 if k == l else np.sqrt(2.0)
                r1.append(k * n + l)
                r2.append(l * n + k)
                c1.append(1.0 / nrm)
                c2.append(sign / nrm)
    return np.array(r1), np.array(r2), np.array(c1), np.array(c2)


def _projected(P, sign: float):
    """Tᵀ (P ⊗ I + sign · I ⊗ P) T (n², n²) of one system by gathers: O(n⁴) memory and work.

    The same matrix as the GEMM with :func:`basis`'s maps, whose (n², n⁴) arrays grow as n⁶
    (1.5 GB each at n = 24: the memory that killed ``delay_margin`` on two 24-state systems)."""
    n = P.shape[-1]
    I = jnp.eye(n, dtype=P.dtype)
    K = (P[:, None, :, None] * I[None, :, None, :] + sign * I[:, None, :, None] * P[None, :, None, :]).reshape(n * n, n * n)
    r1, r2, c1, c2 = (jnp.asarray(x) for x in _basis_index(n))
    c1, c2 = c1.astype(P.dtype), c2.astype(P.dtype)
    KT = K[:, r1] * c1 + K[:, r2] * c2
    return c1[:, None] * KT[r1] + c2[:, None] * KT[r2]


def pencil(A, Ah):
    """The n²×n² matrix K whose real negative eigenvalues λ = −τ² give the unit-modulus z (one system).

    (t − 1)² P((t + 1)/(t − 1)) = t² M₂ + t M₁ + M₀ with M₂ = (A + A_h) ⊕ (A + A_h),
    M₁ = 2(A_h ⊗ I − I ⊗ A_h), M₀ = (A_h − A) ⊕ (A_h − A); in the basis T, with x = [v_s; t v_a]
    and λ = t²: λ [[M₂ˢˢ, 0], [M₁ᵃˢ, M₂ᵃᵃ]] x = −[[M₀ˢˢ, M₁ˢᵃ], [0, M₀ᵃᵃ]] x.
    """
    n = A.shape[-1]
    ns = n * (n + 1) // 2
    if n <= GEMM_MAX:
        _, cp, cm = basis(n)
        cp, cm = jnp.asarray(cp, A.dtype), jnp.asarray(cm, A.dtype)
        Y2, Y0 = (x.reshape(n * n, n * n) for x in jnp.stack([(A + Ah).ravel(), (Ah - A).ravel()]) @ cp)
        Y1 = (2.0 * Ah.ravel() @ cm).reshape(n * n, n * n)
    else:
        Y2, Y0, Y1 = (_projected(P, sign) for P, sign in ((A + Ah, 1.0), (Ah - A, 1.0), (2.0 * Ah, -1.0)))
    top = lapack.solve(Y2[:ns, :ns], jnp.concatenate([Y0[:ns, :ns], Y1[:ns, ns:]], axis=1))
    if ns == n * n:                                   # n = 1: no antisymmetric part
        return -top
    # The second factorisation waits for the first (an optimisation barrier, no copy): kept from before
    # the routing of batched LAPACK calls (lapack.py), which alone keeps each kernel off the pool.
    top, Y2a = jax.lax.optimization_barrier((top, Y2[ns:, ns:]))
    rhs = jnp.concatenate([jnp.zeros_like(Y1[ns:, :ns]), Y0[ns:, ns:]], axis=1) - Y1[ns:, :ns] @ top
    return -jnp.concatenate([top, lapack.solve(Y2a, rhs)], axis=0)


def _candidates(A, Ah, lam, X):
    """Crossing candidates (ω > 0, h > 0) from the eigenpairs of :func:`pencil`, and which are real."""
    n = A.shape[-1]
    ns = n * (n + 1) // 2
    cdt = complex_dtype(A.dtype)
    real_neg = (lam.real < 0) & (jnp.abs(lam.imag) <= REAL_TOL * jnp.abs(lam))
    tau = jnp.sqrt(jnp.where(real_neg, -lam.real, 1.0))
    t = (1j * tau).astype(cdt)
    z = (t + 1) / (t - 1)
    T = jnp.asarray(_symmetric_basis(n), A.dtype)
    V = (T @ jnp.concatenate([X[:ns], X[ns:] / t[None, :]], axis=0)).T.reshape((-1, n, n))   # x = [v_s; t v_a]
    M = A.astype(cdt) + z[:, None, None] * Ah.astype(cdt)
    rho = jnp.sum(jnp.conj(V) * (M @ V), axis=(-2, -1)) / jnp.sum(jnp.abs(V) ** 2, axis=(-2, -1))
    return _crossings(z, rho, real_neg)


def _newton_step(A, Ah, w, h):
    """Increments (dω, dh) of one Newton step on det M = 0, M = jωI − A − A_h e^{−jωh}.

    With a = tr(M⁻¹ ∂M/∂ω) and b = tr(M⁻¹ ∂M/∂h) (the log-derivatives of det M), the real
    increments solve 1 + a dω + b dh = 0 (two real equations).
    """
    cdt = complex_dtype(A.dtype)
    n = A.shape[-1]
    I = jnp.eye(n, dtype=cdt)
    Ac, Ahc = A.astype(cdt), Ah.astype(cdt)
    e = jnp.exp(-1j * w * h).astype(cdt)[..., None, None]
    M = (1j * w).astype(cdt)[..., None, None] * I - Ac - Ahc * e
    Mw = 1j * (I + h[..., None, None] * Ahc * e)
    Mh = 1j * w[..., None, None] * Ahc * e
    Xs = small_solve(M, jnp.concatenate([Mw, Mh], axis=-1))
    a = jnp.trace(Xs[..., :n], axis1=-2, axis2=-1)
    b = jnp.trace(Xs[..., n:], axis1=-2, axis2=-1)
    det = a.real * b.imag - b.real * a.imag
    return -b.imag / det, a.imag / det


def _polish(A, Ah, w, h, iters):
    """``iters`` Newton steps (no derivative); returns (ω, h, settled)."""
    A, Ah = jax.lax.stop_gradient(A), jax.lax.stop_gradient(Ah)

    def step(carry, _):
        w, h = carry
        dw, dh = _newton_step(A, Ah, w, h)
        fin = jnp.isfinite(dw) & jnp.isfinite(dh)
        dw, dh = jnp.where(fin, dw, 0.0), jnp.where(fin, dh, 0.0)
        return (w + dw, h + dh), (jnp.abs(dw) / w, jnp.abs(dh) / h)

    (w1, h1), (rw, rh) = jax.lax.scan(step, (w, h), None, length=iters)
    settled = (rw[-1] <= SETTLED) & (rh[-1] <= SETTLED)
    stayed = (jnp.abs(w1 - w) <= MOVED * w) & (jnp.abs(h1 - h) <= MOVED * h) & (h1 > 0) & (w1 > 0)
    return w1, h1, settled & stayed


def _differentiable_margin(A, Ah, w, h, use):
    """h plus one more Newton increment, evaluated with derivatives, where ``use`` (else h).

    At a simple crossing the derivative of that step is the implicit-function one,
    dh/dp = −(∂det/∂p)/(∂det/∂h) restricted to det = 0; (ω, h) carry none themselves. The step is
    evaluated on a dummy regular system where unused, and a hair off the root where the polish hit
    det M = 0 exactly, so that no NaN enters the gradient through the unselected branch.
    """
    sg = jax.lax.stop_gradient
    n = A.shape[-1]
    dw0, dh0 = _newton_step(sg(A), sg(Ah), w[None], h[None])
    exact = ~(jnp.isfinite(dw0[0]) & jnp.isfinite(dh0[0]))
    h_e = jnp.where(use, jnp.where(exact, h * (1 + 1e-9), h), 1.0)
    w_e = jnp.where(use, w, 1.0)
    A_e = jnp.where(use, A, -jnp.eye(n, dtype=A.dtype))
    Ah_e = jnp.where(use, Ah, jnp.zeros_like(Ah))
    _, dh = _newton_step(A_e, Ah_e, w_e[None], h_e[None])
    return jnp.where(use, h_e + dh[0], h)


def _margin_one(A, Ah, newton: int):
    """(margin, ω at the margin, confirmed, eigenvalues of A + A_h) of one system (unbatched)."""
    sg = jax.lax.stop_gradient
    finite = jnp.all(jnp.isfinite(A)) & jnp.all(jnp.isfinite(Ah))
    A0, Ah0 = (jnp.where(finite, sg(x), 0.0) for x in (A, Ah))
    ev0 = lapack.eigvals(A0 + Ah0)
    hurwitz = jnp.max(ev0.real) < 0
    A1 = jnp.where(hurwitz, A0, -jnp.eye(A.shape[-1], dtype=A.dtype))   # keep the pencil regular
    lam, X = lapack.eig(pencil(A1, Ah0))
    w, h, ok = _candidates(A1, Ah0, lam, X)
    margin, omega, confirmed = _settle(A, Ah, A1, Ah0, w, h, ok, hurwitz, newton)
    return jnp.where(finite, margin, jnp.nan), jnp.where(finite, omega, jnp.nan), finite & confirmed, ev0


def _settle(A, Ah, A1, Ah0, w, h, ok, hurwitz, newton: int):
    """(margin, ω, confirmed) from crossing candidates (ω, h, ok): the smallest delays polished."""
    sg = jax.lax.stop_gradient
    _, top = jax.lax.top_k(-jnp.where(ok, h, jnp.inf), min(POLISH, h.shape[-1]))
    w, h, ok = w[top], h[top], ok[top]
    w_in, h_in = jnp.where(ok, w, 1.0), jnp.where(ok, h, 1.0)
    w_p, h_p, settled = _polish(A1, Ah0, w_in, h_in, newton)
    h_p = jnp.where(settled, h_p, h_in)
    w_p = jnp.where(settled, w_p, w_in)
    hk = jnp.where(ok, h_p, jnp.inf)
    k = jnp.argmin(hk)
    none = ~jnp.any(ok)
    h_out = _differentiable_margin(A, Ah, sg(w_p[k]), sg(hk[k]), settled[k] & hurwitz & ~none)
    margin = jnp.where(none, jnp.inf, h_out)
    margin = jnp.where(hurwitz, margin, 0.0)
    omega = jnp.where(hurwitz & ~none, w_p[k], jnp.nan)
    return margin, omega, ~hurwitz | none | settled[k]


def _candidates_vals(A, Ah, lam, cap: int):
    """Crossing candidates (ω, h, ok) (cap,) from the pencil's eigenvalues alone, and whether at most
    ``cap`` of them are real and negative (else the eigenvector path must decide).

    For each real negative λ, z = (1 + jτ)/(jτ − 1) and the eigenvalue μ of A + zA_h nearest the
    imaginary axis gives ω = Im μ; a true crossing has Re μ ≈ 0, a spurious pair μ_i + conj(μ_j) = 0
    (i ≠ j) has none on the axis (the test :func:`_candidates` applies to the Rayleigh quotient).
    """
    cdt = complex_dtype(A.dtype)
    real_neg = (lam.real < 0) & (jnp.abs(lam.imag) <= REAL_TOL * jnp.abs(lam))
    few = jnp.sum(real_neg) <= cap
    # the real negative ones first (their order does not matter: all of them are kept when few)
    _, pick = jax.lax.top_k(real_neg.astype(A.dtype), cap)
    real_neg, lam = real_neg[pick], lam[pick]
    tau = jnp.sqrt(jnp.where(real_neg, -lam.real, 1.0))
    t = (1j * tau).astype(cdt)
    z = (t + 1) / (t - 1)
    mu = lapack.eigvals(A.astype(cdt) + z[:, None, None] * Ah.astype(cdt))            # (cap, n)
    rho = jnp.take_along_axis(mu, jnp.argmin(jnp.abs(mu.real), axis=-1)[:, None], -1)[:, 0]
    return _crossings(z, rho, real_neg) + (few,)


def _margin_vals_one(A, Ah, newton: int, cap: int):
    """(margin, ω, confirmed, conclusive) of one system from the pencil's eigenvalues without vectors
    (:func:`_candidates_vals`); not conclusive where more than ``cap`` eigenvalues are real negative."""
    finite = jnp.all(jnp.isfinite(A)) & jnp.all(jnp.isfinite(Ah))
    A0, Ah0 = (jnp.where(finite, x, 0.0) for x in (A, Ah))
    hurwitz = jnp.max(lapack.eigvals(A0 + Ah0).real) < 0
    A1 = jnp.where(hurwitz, A0, -jnp.eye(A.shape[-1], dtype=A.dtype))
    w, h, ok, few = _candidates_vals(A1, Ah0, lapack.eigvals(pencil(A1, Ah0)), cap)
    margin, omega, confirmed = _settle(A0, Ah0, A1, Ah0, w, h, ok, hurwitz, newton)
    return (jnp.where(finite, margin, jnp.nan), jnp.where(finite, omega, jnp.nan), finite & confirmed,
            ~finite | ~hurwitz | few)


@partial(jax.jit, static_argnames=("newton", "cap", "chunk"))
def _vals_batched(A, Ah, newton, cap, chunk):
    """Flat batch → margin, ω, confirmed, conclusive (B,) of :func:`_margin_vals_one`."""
    return chunked_map(lambda a, b: _margin_vals_one(a, b, newton, cap), (A, Ah), chunk)


def _valued(A, Ah, newton: int, chunk: int):
    """:func:`_margin_batched`'s (margin, ω, confirmed) of a flat batch from the pencil's eigenvalues;
    the systems with more than ``VALS_CAP`` real negative ones run the eigenvector path."""
    n = A.shape[-1]
    m, w, ok, good = _vals_batched(A, Ah, newton, min(VALS_CAP, n * n), chunk)
    outs, _ = _redo((m, w, ok), np.asarray(good), lambda pick: _margin_batched(A[pick], Ah[pick], newton, chunk))
    return outs


@partial(jax.jit, static_argnames=("newton", "chunk"))
def _margin_batched(A, Ah, newton, chunk):
    batch = A.shape[:-2]
    n = A.shape[-1]
    flat = (A.reshape((-1, n, n)), Ah.reshape((-1, n, n)))
    m, w, ok = chunked_map(lambda a, b: _margin_one(a, b, newton)[:3], flat, chunk)
    return m.reshape(batch), w.reshape(batch), ok.reshape(batch)


def _default_chunk(n: int) -> int:
    """Systems per chunk: about ``CHUNK_BYTES`` (64 MiB) of eigenproblem arrays. Up to ``GEMM_MAX``
    as before (16 n⁴ bytes a system, at least 64 systems); above, some ten (n², n²) complex arrays
    a system (the pencil, its eigenvectors, the gathers, the Rayleigh quotients) and at least one
    system, so n = 24 runs one system at a time (about 50 MB) instead of 64 (over 3 GB)."""
    if n <= GEMM_MAX:
        return chunk_size(16 * n ** 4)
    return int(max(1, min(CHUNK_MAX, CHUNK_BYTES // (160 * n ** 4))))


_margin_cached = cached(_margin_batched)   # the program's exported-function cache (off in the library)


def delay_margin(A, Ah, *, newton: int = DEFAULT_NEWTON, chunk: int | None = None, return_details: bool = False):
    """Delay margin (contract): the smallest constant delay h ≥ 0 at which ẋ = A x + A_h x(t − h)
    has a characteristic root on the imaginary axis, with A + A_h Hurwitz.

    The loop is exponentially stable for every constant delay in [0, margin).

    Parameters
    ----------
    A, Ah : array (..., n, n)
        System and delayed-state matrices; leading batch axes broadcast. A_h may be singular.
    newton : int
        Real Newton steps in (ω, h) that polish each crossing (static).
    chunk : int, optional
        Systems per vectorised chunk (static). Large batches are processed chunk after chunk
        (``lax.map``), so memory stays bounded by one chunk's work arrays; the default picks the
        chunk from n (about 64 MiB of eigenproblem arrays per chunk, at least one system; above
        n = 8 the pencil is assembled by gathers in O(n⁴) memory, about 50 MB a system at n = 24).
    return_details : bool
        Also return the crossing frequency ω at the margin (NaN when there is none) and a boolean
        ``confirmed``: False where the smallest crossing came from an eigenvalue whose Newton polish
        did not settle (the value is then the eigenproblem's, unpolished), or where inputs are not
        finite.

    Returns
    -------
    margin : array (...)
        ``inf`` when the loop is stable for every delay, ``0`` when A + A_h is not Hurwitz, NaN for
        non-finite inputs. Differentiable (``jax.grad``) at a simple crossing.

    Raises
    ------
    ValueError
        When A and A_h are not both n × n.

    Notes
    -----
    One real n²×n² eigenproblem with eigenvectors per system (the crossing frequencies for every
    delay at once) replaces a collocation eigenproblem of size n(N+1) per delay; see the module
    docstring for the method. Float64: the crossing delays are polished to about 1e-14 relative;
    float32 gives about 1e-6 and may misclassify eigenvalues close to the real axis.
    The eigenproblem is LAPACK ``geev`` on the CPU; on GPUs see :func:`rightmost_roots` (non-symmetric
    ``eig``); the rest runs on any device.

    From n = ``VALS_MIN_N`` = 8 to 11, outside ``jit``/``vmap``/``grad`` (and for the systems the sweep
    below does not decide), the n²×n² eigenproblem runs without eigenvectors (about half its work): each of its real negative eigenvalues λ gives z on the
    unit circle, and the eigenvalue of A + zA_h nearest the imaginary axis gives ω (a true crossing
    has it on the axis, a spurious pair does not), the test the Rayleigh quotient makes otherwise. A
    system with more than ``VALS_CAP`` = 8 real negative eigenvalues runs the eigenvector path. The
    crossings are polished as before: the same margins to about 1e-14 relative on the test systems
    (``tests/test_batched_margin_vals.py``).

    From n = ``SWEEP_MIN_N`` = 12, outside ``jit``/``vmap``/``grad`` (values known), the crossings
    come first from a sweep of θ ∈ [0, π] over the n×n eigenvalues of A + A_h e^{−jθ} (65 complex
    n×n eigenproblems instead of one real n²×n² one): each branch near the imaginary axis is matched
    between neighbouring θ (by λ + Δθ λ′, unambiguously both ways) and modelled by the cubic Hermite
    interpolant of λ and λ′ on each step, checked by its trapezoid residual, and a crossing is a sign
    change of its real part; the crossings are polished as the pencil's. A system where a match is
    ambiguous, a model fails, the count right of the axis changes otherwise, or a branch grazes the
    axis (it could cross twice within one step) runs the pencil. This is a numerical argument, not
    a proof (a branch that turns back to the axis within one step, sharper than its cubic, could hide
    two crossings). Against the pencil on 400 systems of order 12 and 16 (300 random, 100 with a
    closed form) it agreed to 1e-10 where it decided (``tests/test_batched_margin_sweep.py``,
    ``-m slow``); ``chunk`` applies to the pencil only.

    References
    ----------
    J. Chen, G. Gu, C. N. Nett, "A new method for computing delay margins for stability of linear
    delay systems", Systems & Control Letters 26 (1995) 107–117.

    Examples
    --------
    >>> import jax; jax.config.update("jax_enable_x64", True)
    >>> import numpy as np; from jaxdelay import delay_margin
    >>> round(float(delay_margin([[-1.0]], [[-2.0]])), 6)     # acos(−1/2)/sqrt(3)
    1.2092
    """
    dt = float_dtype(A, Ah)
    batch = batch_shape((A, 2), (Ah, 2))
    A = broadcast_batch(A, batch, 2, dt)
    Ah = broadcast_batch(Ah, batch, 2, dt)
    if A.shape[-1] != A.shape[-2] or Ah.shape[-2:] != A.shape[-2:]:
        raise ValueError(f"Incompatible dimensions: A is {A.shape[-2:]} and Ah is {Ah.shape[-2:]}; both must be n×n")
    n = A.shape[-1]
    traced = any(isinstance(x, jax.core.Tracer) for x in (A, Ah))
    if n >= SWEEP_MIN_N and A.size and not traced:
        m, w, ok = (x.reshape(batch) for x in _swept(A.reshape((-1, n, n)), Ah.reshape((-1, n, n)), int(newton)))
        return (m, w, ok) if return_details else m
    chunk = int(chunk) if chunk else _default_chunk(n)
    if VALS_MIN_N <= n < SWEEP_MIN_N and A.size and not traced:
        flat = (A.reshape((-1, n, n)), Ah.reshape((-1, n, n)))
        m, w, ok = (x.reshape(batch) for x in _valued(*flat, int(newton), chunk))
        return (m, w, ok) if return_details else m
    m, w, ok = _margin_cached(A, Ah, newton=int(newton), chunk=chunk)
    return (m, w, ok) if return_details else m


# --------------------------------------------------------------------------------------------
# From n = SWEEP_MIN_N: the crossings from a sweep of θ over the n×n eigenvalues of A + A_h e^{−jθ}

SWEEP_MIN_N = 12       # from this n (outside jit/vmap) the sweep runs first: n(n²) eig work instead of n⁶
SWEEP = 64             # steps of θ on [0, π]
SWEEP_MATCH = 0.25     # a branch's predicted next eigenvalue: nearest ≤ this × second nearest (matched)
SWEEP_MODEL = 0.05     # the trapezoid residual of a branch over a step ≤ this × its chord (the cubic is trusted)
SWEEP_CLEAR = 8.0      # the cubic's |Re λ| stays above this × the residual away from a crossing
SWEEP_NEAR = 3.0       # an eigenvalue within this many steps |Δθ λ′| of the axis: its branch is checked
SWEEP_SUB = 16         # points of each step's cubic where its real part is read


def _hermite(t):
    """Cubic Hermite basis on [0, 1] at t (m,): rows for p(0), p′(0), p(1), p′(1)."""
    t2, t3 = t * t, t * t * t
    return jnp.stack([2 * t3 - 3 * t2 + 1, t3 - 2 * t2 + t, -2 * t3 + 3 * t2, t3 - t2])


def _sweep_one(A, Ah, newton: int, steps: int):
    """(margin, ω, confirmed, conclusive) of one system from a sweep of θ over the eigenvalues of
    F(θ) = A + A_h e^{−jθ} (unbatched; the arguments carry no derivative here).

    s = jω is a root at delay h exactly when jω is an eigenvalue of F(θ) with θ = ωh mod 2π; by
    conjugation θ ∈ [0, π] with ω of either sign covers θ ∈ [0, 2π) (ω < 0 at θ is −ω at 2π − θ).
    F is sampled at ``steps`` + 1 points; each eigenvalue λ carries λ′ = (V⁻¹ F′ V)ᵢᵢ, and each
    eigenvalue is matched to the one nearest its prediction λ + Δθ λ′ at the next point. On each
    step a branch is the cubic Hermite interpolant of (λ, λ′) at both ends, trusted when the trapezoid
    residual |λ₁ − λ₀ − Δθ (λ₀′ + λ₁′)/2| is at most ``SWEEP_MODEL`` × the chord. A crossing is a sign change of
    the cubic's real part (read at ``SWEEP_SUB`` + 1 points); away from it the real part must stay
    ``SWEEP_CLEAR`` × the residual off the axis (a branch grazing the axis, which could cross twice
    within a step, is not conclusive). The crossings with the smallest delays are polished by
    :func:`_polish`, as the pencil's are. Conclusive where every match is unambiguous and every branch
    passes; the rest goes to the pencil.
    """
    cdt = complex_dtype(A.dtype)
    n = A.shape[-1]
    finite = jnp.all(jnp.isfinite(A)) & jnp.all(jnp.isfinite(Ah))
    A0, Ah0 = (jnp.where(finite, x, 0.0) for x in (A, Ah))
    hurwitz = jnp.max(lapack.eigvals(A0 + Ah0).real) < 0
    A1 = jnp.where(hurwitz, A0, -jnp.eye(n, dtype=A.dtype))
    dth = np.pi / steps
    theta = jnp.linspace(0.0, np.pi, steps + 1, dtype=A.dtype)
    e = jnp.exp(-1j * theta).astype(cdt)[:, None, None]
    Ahc = Ah0.astype(cdt)
    lam, V = lapack.eig(A1.astype(cdt) + Ahc * e)
    dlam = jnp.diagonal(lapack.solve(V, (-1j * e * Ahc) @ V), axis1=-2, axis2=-1)     # λ′ = (V⁻¹ F′ V)ᵢᵢ
    lam0, dl0 = lam[:-1], dth * dlam[:-1]
    tiny = 1e-12 * (1.0 + jnp.abs(lam0))
    dist = jnp.abs((lam0 + dl0)[:, :, None] - lam[1:, None, :])                        # (steps, n, n)
    near, j = jax.lax.top_k(-dist, 2)
    j = j[..., 0]
    back = jnp.argmin(jnp.abs((lam[1:] - dth * dlam[1:])[:, None, :] - lam0[:, :, None]), axis=1)   # (steps, n)
    lam1 = jnp.take_along_axis(lam[1:], j, -1)
    dl1 = dth * jnp.take_along_axis(dlam[1:], j, -1)
    # only branches that come near the axis need a match and a model: |Re λ| within SWEEP_NEAR steps
    near0 = jnp.abs(lam0.real) <= SWEEP_NEAR * jnp.abs(dl0) + tiny
    near_next = jnp.abs(lam[1:].real) <= SWEEP_NEAR * dth * jnp.abs(dlam[1:]) + tiny
    relevant = near0 | jnp.take_along_axis(near_next, j, -1)
    hit = jnp.sum(jax.nn.one_hot(j, n, dtype=jnp.int32) * relevant[..., None], axis=1)             # (steps, n)
    mutual = jnp.take_along_axis(back, j, -1) == jnp.arange(n)
    matched = jnp.all(~relevant | (mutual & (-near[..., 0] <= SWEEP_MATCH * -near[..., 1])), axis=-1)
    matched = matched & jnp.all((hit == 1) | ((hit == 0) & ~near_next), axis=-1)
    # the count of eigenvalues right of the axis changes by the relevant branches' sign changes only
    right0, right1 = jnp.sum(lam0.real > 0, axis=-1), jnp.sum(lam[1:].real > 0, axis=-1)
    flips = jnp.sum(jnp.where(relevant, (lam1.real > 0).astype(jnp.int32) - (lam0.real > 0), 0), axis=-1)
    matched = jnp.all(matched & (right1 - right0 == flips))
    chord = lam1 - lam0
    resid = jnp.abs(chord - 0.5 * (dl0 + dl1)) + tiny
    model = ~relevant | (resid <= SWEEP_MODEL * jnp.abs(chord) + 2 * tiny)
    t = jnp.linspace(0.0, 1.0, SWEEP_SUB + 1, dtype=A.dtype)
    coef = jnp.stack([lam0, dl0, lam1, dl1], axis=-1)                                   # (steps, n, 4)
    x = (coef @ _hermite(t).astype(cdt)).real                                           # (steps, n, SUB+1)
    change = (x[..., :-1] * x[..., 1:] < 0) & relevant[..., None]
    count = jnp.sum(change, axis=-1)
    i = jnp.argmax(change, axis=-1)
    clear = SWEEP_CLEAR * resid
    k = jnp.arange(SWEEP_SUB + 1)
    away = (k[None, None, :] != i[..., None]) & (k[None, None, :] != i[..., None] + 1)
    far = ~relevant | (jnp.min(jnp.where((count[..., None] == 0) | away, jnp.abs(x), jnp.inf), axis=-1) > clear)
    cross = count == 1
    conclusive = finite & matched & jnp.all(model & far & (count <= 1))
    xi, xj = jnp.take_along_axis(x, i[..., None], -1)[..., 0], jnp.take_along_axis(x, i[..., None] + 1, -1)[..., 0]
    tc = (i + xi / jnp.where(cross, xi - xj, 1.0)) / SWEEP_SUB
    lam_c = jnp.sum(coef * _hermite(tc.reshape(-1)).T.reshape(tc.shape + (4,)).astype(cdt), axis=-1)
    th = theta[:-1, None] + dth * tc
    w = lam_c.imag
    conclusive = conclusive & jnp.all(~cross | (jnp.abs(w) > 1e-9 * (1.0 + jnp.abs(lam_c))))
    h = jnp.where(w > 0, th, 2 * np.pi - th) / jnp.where(cross, jnp.abs(w), 1.0)
    h, w = jnp.where(cross, h, jnp.inf).reshape(-1), jnp.abs(w).reshape(-1)
    _, top = jax.lax.top_k(-h, POLISH)
    w, h = w[top], h[top]
    ok = jnp.isfinite(h)
    w_in, h_in = jnp.where(ok, w, 1.0), jnp.where(ok, h, 1.0)
    w_p, h_p, settled = _polish(A1, Ah0, w_in, h_in, newton)
    hk = jnp.where(ok, jnp.where(settled, h_p, h_in), jnp.inf)
    kk = jnp.argmin(hk)
    none = ~jnp.any(ok)
    use = settled[kk] & hurwitz & ~none
    margin = jnp.where(none, jnp.inf, _differentiable_margin(A0, Ah0, jnp.where(use, w_p[kk], 1.0), hk[kk], use))
    margin = jnp.where(hurwitz, margin, 0.0)
    omega = jnp.where(hurwitz & ~none, jnp.where(settled[kk], w_p[kk], w_in[kk]), jnp.nan)
    # a crossing whose polish did not settle goes to the pencil too (it decides ``confirmed`` there)
    return margin, omega, ~hurwitz | (conclusive & (none | settled[kk]))


@partial(jax.jit, static_argnames=("newton", "steps", "chunk"))
def _sweep_batched(A, Ah, newton, steps, chunk):
    """Flat batch → margin, ω, conclusive (B,) of :func:`_sweep_one`."""
    return chunked_map(lambda a, b: _sweep_one(a, b, newton, steps), (A, Ah), chunk)


def _swept(A, Ah, newton: int):
    """:func:`_margin_batched`'s (margin, ω, confirmed) of a flat batch by the sweep; the systems it
    does not decide run the pencil (from its eigenvalues, :func:`_valued`)."""
    n = A.shape[-1]
    chunk = chunk_size(16 * (SWEEP + 1) * n * n * (6 + SWEEP_SUB))
    m, w, good = _sweep_batched(A, Ah, newton, SWEEP, chunk)
    outs, _ = _redo((m, w, jnp.ones(m.shape, bool)), np.asarray(good),
                    lambda pick: _valued(A[pick], Ah[pick], newton, _default_chunk(n)))
    return outs


def _crossings(z, rho, real_neg):
    """(ω, h, ok) of the candidate crossings: z on the unit circle and ρ the eigenvalue of A + zA_h (or its Rayleigh
    quotient) that should lie on the imaginary axis; ok where it does (to :data:`RAYLEIGH_TOL`) at ω > 0 and θ > 0."""
    on_axis = jnp.abs(rho.real) <= RAYLEIGH_TOL * jnp.abs(rho)
    w = rho.imag
    # ω < 0 is the mirror crossing (−ω, z̄): same delay
    z = jnp.where(w < 0, jnp.conj(z), z)
    w = jnp.abs(w)
    theta = jnp.mod(-jnp.angle(z), 2 * jnp.pi)
    ok = real_neg & on_axis & (w > 0) & (theta > 0)
    h = jnp.where(ok, theta / jnp.where(ok, w, 1.0), jnp.inf)
    return w, h, ok
