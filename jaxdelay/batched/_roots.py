"""Rightmost characteristic roots of ẋ = A x + A_h x(t − h): spectral collocation, then Newton.

The infinitesimal generator of the delay equation acts on the history segment on [−h, 0]. Its
Chebyshev collocation on N + 1 nodes (Breda, Maset and Vermiglio) is an n(N+1) matrix whose
rightmost eigenvalues converge spectrally fast to the rightmost roots of
det M(s) = 0, M(s) = sI − A − A_h e^{−sh}. A few Newton steps on that determinant then polish
each one to machine precision. Every root satisfies |s| ≤ ‖A‖ + ‖A_h‖ e^{−Re(s) h}: eigenvalues
that do not are spurious and dropped, and the same bound says how large |s|·h the collocation
must resolve to miss nothing right of the found abscissa, which sets N (two passes when the
values are known). Neither step carries a derivative: the polished root is attached to
(A, A_h, h) by a custom JVP rule, the implicit function theorem with the null vectors of M(s).
"""
from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

from .._aot import cached
from ._common import batch_shape, broadcast_batch, chunk_size, chunked_map, complex_dtype, float_dtype
from . import lapack
from ._linalg import solve as small_solve

DEFAULT_NODES = 10      # collocation intervals where they cannot be chosen from the data (traced inputs)
DEFAULT_NEWTON = 3
NODE_LADDER = (4, 6, 8, 10, 12, 16, 20, 24, 32, 40, 48, 64)   # the N the default choice picks from
PASS1_QUANTILE = 0.95   # the first pass sizes N for this share of the batch; the rest is re-run
NEWTON_UNROLL_MAX = 3   # above this n the Newton solves go to LAPACK (1.5× faster at n = 6, equal at n ≤ 4; compiles faster)
SIMPLE_TOL = 1e-8       # relative size of u^H M'(s) v (and σ_{n−1}) below which a root counts as multiple
GROUP_MIN_N = 6         # from this n the first pass groups systems by their own N (the eig dominates)
PLAUSIBLE = 1.02        # slack on |s| ≤ ‖A‖ + ‖A_h‖ e^{−Re(s) h} for collocation eigenvalues
CERT_MIN_N = 6          # from this n the default N of the abscissa is certified by a count (eig dominates)
CERT_NODES = 3          # collocation intervals of the certified path's starts
CERT_ROOTS = 8          # roots the certified path polishes (and divides out of the count), at least
CERT_SAMPLES = 3        # points of the argument-principle count on [0, W] per state (at least 32)
CERT_STRETCH = 2.5      # the count's points are W sinh(c t)/sinh(c), t uniform: 2.4× denser near ω = 0
CERT_STEP = np.pi / 4   # largest phase step of det M between neighbouring points the count accepts


def _cheb(N: int) -> np.ndarray:
    """Chebyshev differentiation matrix on x_j = cos(jπ/N), j = 0..N (Trefethen, Spectral Methods in MATLAB)."""
    x = np.cos(np.pi * np.arange(N + 1) / N)
    c = np.hstack([2.0, np.ones(N - 1), 2.0]) * (-1.0) ** np.arange(N + 1)
    X = np.tile(x, (N + 1, 1)).T
    dX = X - X.T
    D = np.outer(c, 1.0 / c) / (dX + np.eye(N + 1))
    return D - np.diag(D.sum(axis=1))


def generator_matrix(A, Ah, h, N: int = DEFAULT_NODES):
    """Collocation of the infinitesimal generator: shape (..., n(N+1), n(N+1)).

    Block row 0 is the boundary condition u'(0) = A u(0) + A_h u(−h); block rows 1..N are the
    derivative (2/h) D ⊗ I at the nodes θ_j = (h/2)(cos(jπ/N) − 1). ``h`` must be > 0 here.

    Parameters
    ----------
    A, Ah : array (..., n, n)
    h : array (...)
        The constant delays (> 0).
    N : int
        Collocation intervals (Chebyshev nodes N + 1).

    Returns
    -------
    array (..., n(N+1), n(N+1))
        Its eigenvalues approximate the rightmost characteristic roots (:func:`rightmost_roots`).
    """
    n = A.shape[-1]
    D = jnp.asarray(_cheb(N)[1:], dtype=A.dtype)                     # (N, N+1)
    I = jnp.eye(n, dtype=A.dtype)
    lower = jnp.kron(D, I)                                           # (nN, n(N+1))
    lower = (2.0 / h)[..., None, None] * lower
    zeros = jnp.zeros(A.shape[:-1] + (n * (N - 1),), A.dtype)
    top = jnp.concatenate([A, zeros, Ah], axis=-1)                   # (..., n, n(N+1))
    return jnp.concatenate([top, jnp.broadcast_to(lower, A.shape[:-2] + lower.shape[-2:])], axis=-2)


def resolved_scale(N: int, newton: int = DEFAULT_NEWTON) -> float:
    """Largest |s|·h at which the N-interval collocation is trusted: every root with smaller |s|·h
    has an eigenvalue from which ``newton`` steps converge to it, and every such eigenvalue
    polishes to a root.

    Measured on scalar equations against Lambert W (1500 random (a, b, h), all branches |k| ≤ 40):
    with 3 Newton steps the first failure was at |s|h = 1.96, 4.06, 6.08, 8.05, 10.0, 15.1, 22.2,
    28.8, 41.5 for N = 4, 6, 8, 10, 12, 16, 20, 24, 32; with 2 steps at 1.18, 2.78, 4.78, 6.62,
    8.60, 13.0, 19.2, 24.3, 40.2. Returned: 0.9·(N − 2) for ≥ 3 steps, 0.9·(N − 3.5) for 2, and
    1.5 less per step below that (not measured).
    """
    return 0.9 * max(N - 2.0 - 1.5 * max(3 - newton, 0), 0.0)


def nodes_for_scale(R, newton: int = DEFAULT_NEWTON) -> int:
    """The smallest N of ``NODE_LADDER`` whose :func:`resolved_scale` is ≥ R (the largest if none)."""
    for N in NODE_LADDER:
        if resolved_scale(N, newton) >= R:
            return N
    return NODE_LADDER[-1]


def _norm2(M):
    """Spectral norm of a stack (..., n, n) (the largest singular value)."""
    return lapack.svd(M, compute_uv=False)[..., 0]


def _root_scale(nA, nAh, h, alpha):
    """R = h (‖A‖ + ‖A_h‖ e^{−α h}): every root with Re s ≥ α has |s|·h ≤ R, since s is an
    eigenvalue of A + A_h e^{−sh}. ``alpha = −inf`` (nothing known) gives inf (0 when A_h = 0)."""
    return h * (nA + jnp.where(nAh > 0, nAh * jnp.exp(-alpha * h), 0.0))


@jax.jit
def _first_guess(A, Ah, h):
    """R of each system at α = the spectral abscissa of A + A_h, clipped to [−1/h, 0] (a guess:
    the verification after the first pass decides)."""
    a0 = lapack.eigvals(A + Ah).real.max(-1)
    a0 = jnp.clip(a0, -1.0 / jnp.where(h > 0, h, 1.0), 0.0)
    R = _root_scale(_norm2(A), _norm2(Ah), h, a0)
    return jnp.where(h > 0, R, 0.0)


def _concrete(x):
    """x as a NumPy array, or None inside jit/vmap (values not known yet)."""
    try:
        return np.asarray(jax.lax.stop_gradient(x))
    except (jax.errors.ConcretizationTypeError, jax.errors.TracerArrayConversionError):
        return None


def nodes_for(A, Ah, h, newton: int = DEFAULT_NEWTON) -> int:
    """The collocation size of the first pass of :func:`rightmost_roots` for these inputs:
    :func:`nodes_for_scale` of the 95th percentile over the batch of R = h (‖A‖ + ‖A_h‖ e^{−α₀h}),
    α₀ the spectral abscissa of A + A_h clipped to [−1/h, 0]. ``DEFAULT_NODES`` inside
    ``jit``/``vmap``. (The verified choice, second pass included, is made by ``rightmost_roots``.)"""
    A, Ah, h = _prepare(A, Ah, h)
    R = _concrete(_first_guess_cached(*(jax.lax.stop_gradient(x) for x in (A, Ah, h)))) if A.size else np.zeros(0)
    if R is None:
        return DEFAULT_NODES
    R = R[np.isfinite(R)]
    return nodes_for_scale(np.quantile(R, PASS1_QUANTILE), newton) if R.size else NODE_LADDER[0]


def _trace_solve(M, R):
    """tr(M⁻¹ R) for stacks of n×n: unrolled elimination for small n, LAPACK above."""
    X = small_solve(M, R) if M.shape[-1] <= NEWTON_UNROLL_MAX else lapack.solve(M, R)
    return jnp.trace(X, axis1=-2, axis2=-1)


def _char_matrices(A, Ah, h, s):
    """M(s) = sI − A − A_h e^{−sh} and M′(s) = I + h A_h e^{−sh} for roots s (k,): shapes (k, n, n)."""
    cdt = s.dtype
    I = jnp.eye(A.shape[-1], dtype=cdt)
    Ahe = Ah.astype(cdt) * jnp.exp(-s * h)[:, None, None]
    return s[:, None, None] * I - A.astype(cdt) - Ahe, I + h * Ahe


def _newton_step(A, Ah, h, s):
    """One Newton step on det M(s): Δ = det M / (det M)′ = 1 / tr(M⁻¹ M′)."""
    M, Mp = _char_matrices(A, Ah, h, s)
    return 1.0 / _trace_solve(M, Mp)


def _newton(A, Ah, h, s, iters: int):
    """``iters`` Newton steps; returns the refined s and |Δs| of the last step (``iters = 0``: of a
    step computed but not taken, so the status still says whether s is near a root)."""
    def step(s, _):
        ds = _newton_step(A, Ah, h, s)
        ds = jnp.where(jnp.isfinite(ds), ds, 0.0)
        return s - ds, jnp.abs(ds)

    if iters == 0:
        return s, step(s, None)[1]
    s, dss = jax.lax.scan(step, s, None, length=iters)
    return s, dss[-1]


def _null_vectors(M):
    """Unit left/right null vectors u, v of (nearly) singular M (k, n, n), and σ_{n−1}(M) (inf for n = 1)."""
    U, S, Vh = lapack.svd(M)
    u, v = U[..., :, -1], jnp.conj(Vh[..., -1, :])
    second = S[..., -2] if M.shape[-1] > 1 else jnp.full(S.shape[:-1], jnp.inf, S.dtype)
    return u, v, second


@jax.custom_jvp
def _implicit_roots(A, Ah, h, s, valid):
    """Identity on the (already polished) roots s; the JVP rule below gives ds/d(A, A_h, h)."""
    return s


@_implicit_roots.defjvp
def _implicit_roots_jvp(primals, tangents):
    """Implicit function theorem on M(s) v = 0: with u^H M(s) = 0,

        ds = u^H (dA + dA_h e^{−sh} − s A_h e^{−sh} dh) v / (u^H (I + h A_h e^{−sh}) v).

    Zero where ``valid`` is False or the root is not simple (u^H M′ v ≈ 0: defective; σ_{n−1} ≈ 0:
    more than one null vector), so no NaN or inf reaches a gradient.
    """
    A, Ah, h, s, valid = primals
    dA, dAh, dh = tangents[:3]
    cdt = s.dtype
    s0 = jnp.where(valid, s, 0.0)
    M, Mp = _char_matrices(A, Ah, h, s0)
    u, v, second = _null_vectors(M)
    uc = jnp.conj(u)
    den = jnp.einsum("ki,kij,kj->k", uc, Mp, v)
    e = jnp.exp(-s0 * h)
    uAhv = jnp.einsum("ki,ij,kj->k", uc, Ah.astype(cdt), v)
    nAhe = jnp.linalg.norm(Ah) * jnp.abs(e)
    size = 1.0 + jnp.abs(s0) + jnp.linalg.norm(A) + nAhe          # the size of the terms of M(s)
    simple = valid & (jnp.abs(den) > SIMPLE_TOL * (1.0 + h * nAhe)) & (second > SIMPLE_TOL * size)
    w = jnp.where(simple, 1.0 / jnp.where(simple, den, 1.0), 0.0)      # (k,)
    uv = uc[:, :, None] * v[:, None, :] * w[:, None, None]              # (k, n, n): ∂s/∂A
    ds = (jnp.einsum("kij,ij->k", uv, dA.astype(cdt))
          + e * jnp.einsum("kij,ij->k", uv, dAh.astype(cdt))
          - w * s0 * e * uAhv * dh.astype(cdt))
    return s, ds


def _starts(A, Ah, h, num: int, N: int):
    """Newton starting points: the ``num`` rightmost collocation eigenvalues (h > 0) or
    eigenvalues of A + A_h (h = 0), −inf where there are fewer, NaN for NaN/inf input. Eigenvalues that violate
    |s| ≤ ‖A‖ + ‖A_h‖ e^{−Re(s) h} (true for every root, s being an eigenvalue of A + A_h e^{−sh})
    are spurious and dropped. No derivative."""
    cdt = complex_dtype(A.dtype)
    n = A.shape[-1]
    positive = h > 0
    ev = lapack.eigvals(generator_matrix(A, Ah, jnp.where(positive, h, 1.0), N)).astype(cdt)
    bound = _norm2(A) + _norm2(Ah) * jnp.exp(-ev.real * h)
    key = jnp.where(jnp.abs(ev) <= PLAUSIBLE * bound + 1e-8, ev.real, -jnp.inf)
    k = min(num, ev.shape[-1])
    key, idx = jax.lax.top_k(key, k)
    start = jnp.where(key > -jnp.inf, ev[idx], -jnp.inf + 0j)
    ev0 = lapack.eigvals(A + Ah).astype(cdt)
    k0 = min(num, n)
    start0 = ev0[jax.lax.top_k(ev0.real, k0)[1]]
    start0 = jnp.concatenate([start0, jnp.full((k - k0,), -jnp.inf + 0j, dtype=cdt)])
    defined = jnp.isfinite(A).all() & jnp.isfinite(Ah).all() & jnp.isfinite(h)
    return jnp.where(defined, jnp.where(positive, start, start0), jnp.nan + 0j)


def _roots_one(A, Ah, h, num: int, N: int, newton: int):
    """The ``num`` rightmost roots of one system, sorted by decreasing real part, and the status
    (True where the Newton polish converged, or the entry is a padding −inf) (unbatched)."""
    sg = jax.lax.stop_gradient
    A0, Ah0, h0 = sg(A), sg(Ah), sg(h)
    start = _starts(A0, Ah0, h0, num, N)
    finite = jnp.isfinite(start)
    s_in = jnp.where(finite, start, 0.0)
    s_ref, last = _newton(A0, Ah0, h0, s_in, newton)
    # Keep the polished root only where Newton settled near its start (it did not jump to another root).
    ok = (finite & jnp.isfinite(s_ref) & (jnp.abs(s_ref - s_in) <= 1e-2 * (1.0 + jnp.abs(s_in)))
          & (last <= 1e-6 * (1.0 + jnp.abs(s_ref))))
    s = jnp.where(ok, s_ref, start)
    s = _implicit_roots(A, Ah, h, s, ok)
    order = jnp.argsort(-sg(s).real)
    return s[order], (ok | ~finite)[order]


def _roots_checked(A, Ah, h, num: int, N: int, newton: int, depth: int = 1):
    """:func:`_roots_one` plus whether the collocation resolves every root right of the ``depth``-th
    returned one (R = h (‖A‖ + ‖A_h‖ e^{−α h}) ≤ resolved_scale(N, newton) at α its real part;
    always at h = 0), and R. A root among the first ``depth`` whose polish did not settle makes
    the system unresolved (its N is too small to trust that start)."""
    s, ok = _roots_one(A, Ah, h, num, N, newton)
    re = jax.lax.stop_gradient(s).real
    d = min(depth, num)
    head_ok, head_re = ok[:d], re[:d]
    polished = head_ok & jnp.isfinite(head_re)
    alpha = jnp.min(jnp.where(polished, head_re, jnp.inf))
    alpha = jnp.where(jnp.any(polished), alpha, -jnp.inf)
    A0, Ah0, h0 = (jax.lax.stop_gradient(x) for x in (A, Ah, h))
    R = _root_scale(_norm2(A0), _norm2(Ah0), h0, alpha)
    unsettled = jnp.any(~head_ok & jnp.isfinite(head_re))
    return s, ok, (h0 <= 0) | ((R <= resolved_scale(N, newton)) & ~unsettled), R


def _slogdet_sign(M):
    """det M / |det M| of a stack (..., n, n) (0 where det M = 0), through routed LAPACK LU."""
    return lapack.call(lambda X: jnp.linalg.slogdet(X)[0][..., None, None], M)[..., 0, 0]


def _count_right(A, Ah, h, beta, F, use, samples: int):
    """Number of roots with Re s > β of det M(s) / Π (s − r), r ∈ F where ``use`` (h > 0, one
    system), by the argument principle, and whether the count is conclusive.

    F must be closed under conjugation (where used), off the line Re s = β and inside
    |s| < |β + jW|. Every root with Re s ≥ β has |s| ≤ R' = ‖A‖ + ‖A_h‖ e^{−βh}. The contour is the
    segment Re s = β, |Im s| ≤ W = 2R' (points W sinh(c t)/sinh(c), c = ``CERT_STRETCH``), and the arc |s| = |β + jW| right of it, where
    X = (A + A_h e^{−sh})/s has ‖X‖ ≤ 1/2, so det M = sⁿ det(I − X) and
    log det(I − X) = Σ Log(1 − λᵢ(X)) is analytic there (no root, no branch cut), as is each
    Log(1 − r/s). The phase on the arc therefore follows from one n×n eigenproblem at s = β + jW;
    on the segment it is unwrapped from ``samples`` determinants on ω ∈ [0, W] (the lower half
    mirrors the upper: real data). With φ = arg(β + jW) and m the number of points of F used,

        Z = ((n − m) φ + Im[log det(I − X) − Σ Log(1 − r/s)]_{s = β + jW} − Δ_{0→W} arg g(β + jω)) / π.

    Dividing out the polished roots takes the fast phase turns near them off the segment, so the
    segment can pass close to them. Conclusive where every determinant is finite and nonzero, every
    phase step between neighbouring points is ≤ ``CERT_STEP`` (a root near the segment turns the
    phase by about π within a step: it is seen, never skipped) and Z is within 0.1 of an integer.
    """
    cdt = complex_dtype(A.dtype)
    n = A.shape[-1]
    Rp = _norm2(A) + _norm2(Ah) * jnp.exp(-beta * h)
    W = jnp.maximum(2.0 * Rp, 1e-3 * (1.0 + jnp.abs(beta)))
    # denser where the roots are (|ω| ≤ R' = W/2: there the phase turns), sparser beyond
    w = W * jnp.sinh(CERT_STRETCH * jnp.linspace(0.0, 1.0, samples, dtype=A.dtype)) / np.sinh(CERT_STRETCH)
    s = (beta + 1j * w).astype(cdt)
    M, _ = _char_matrices(A, Ah, h, s)
    d = s[:, None] - F[None, :]
    unit = jnp.where(use[None, :], jnp.conj(d) / jnp.abs(jnp.where(use[None, :], d, 1.0)), 1.0)
    sign = _slogdet_sign(M) * jnp.prod(unit, axis=1)
    step = jnp.angle(sign[1:] * jnp.conj(sign[:-1]))
    fine = jnp.all(jnp.abs(sign) > 0.5) & (jnp.max(jnp.abs(step)) <= CERT_STEP)
    sW = s[-1]
    X = (A.astype(cdt) + Ah.astype(cdt) * jnp.exp(-sW * h)) / sW
    far = jnp.sum(jnp.angle(1.0 - lapack.eigvals(X))) - jnp.sum(jnp.where(use, jnp.angle(1.0 - F / sW), 0.0))
    Z = ((n - jnp.sum(use)) * jnp.arctan2(W, beta) + far - jnp.sum(step)) / jnp.pi
    Zr = jnp.round(Z)
    return Zr, fine & jnp.isfinite(Z) & (jnp.abs(Z - Zr) <= 0.1)


def _certified_one(A, Ah, h, num: int, N: int, newton: int, samples: int):
    """:func:`_roots_one` at a small N, and whether its first root is certified the spectral abscissa.

    The line Re s = β is put below the first root α (halfway to the next distinct real part among
    the polished roots, at most one grid step of the count below α), and :func:`_count_right`,
    with every distinct polished root (and its conjugate) divided out, must find no root right
    of it: then the polished roots right of β are all the roots there, and the first returned
    root is the rightmost. h = 0 needs no count (the starts are the eigenvalues of A + A_h,
    whatever N). Anything else is not certified.
    """
    s, ok = _roots_one(A, Ah, h, num, N, newton)
    sg = jax.lax.stop_gradient
    A0, Ah0, h0, s0 = sg(A), sg(Ah), sg(h), sg(s)
    positive = h0 > 0
    h1 = jnp.where(positive, h0, 1.0)
    valid = ok & jnp.isfinite(s0)
    re = jnp.where(valid, s0.real, -jnp.inf)
    alpha = re[0]                                   # s is sorted by decreasing real part
    a = jnp.where(jnp.isfinite(alpha), alpha, 0.0)
    nxt = jnp.max(jnp.where(re < a - 1e-9 * (1.0 + jnp.abs(a)), re, -jnp.inf))
    grid = 2.0 * (_norm2(A0) + _norm2(Ah0) * jnp.exp(-a * h1)) / (samples - 1)
    beta = a - jnp.minimum(0.5 * (a - nxt), grid)
    rho = jnp.abs(beta + 2j * (_norm2(A0) + _norm2(Ah0) * jnp.exp(-beta * h1)))
    u = s0.real + 1j * jnp.abs(s0.imag)             # the roots moved to the upper half-plane
    i = jnp.arange(u.shape[-1])
    same = (jnp.abs(u[:, None] - u[None, :]) <= 1e-6 * (1.0 + jnp.abs(u[:, None]))) & valid[None, :]
    first = valid & ~jnp.any(same & (i[None, :] < i[:, None]), axis=1)
    upper = first & (jnp.abs(u) < 0.9 * rho) & (u.real != beta)
    F = jnp.concatenate([u, jnp.conj(u)])           # closed under conjugation
    use = jnp.concatenate([upper, upper & (u.imag > 1e-9 * (1.0 + jnp.abs(u)))])
    Z, conclusive = _count_right(A0, Ah0, h1, beta, F, use, samples)
    counted = conclusive & (Z == 0) & upper[0]
    return s, ok, valid[0] & jnp.where(positive, counted, True)


@partial(jax.jit, static_argnames=("num", "N", "newton", "samples"))
def _certified_batched(A, Ah, h, num, N, newton, samples):
    """Flat batch → roots (B, num), status (B, num), certified (B,) of :func:`_certified_one`."""
    n = A.shape[-1]
    m = n * (N + 1)
    one = lambda a, b, c: _certified_one(a, b, c, num, N, newton, samples)
    return chunked_map(one, (A, Ah, h), chunk_size(max(64 * m * m, 64 * samples * n * n)))


def _certified(A, Ah, h, num: int, newton: int):
    """Default-N roots of a flat batch whose first root is the certified abscissa: the small
    collocation and the count of :func:`_certified_one` first; the systems it does not certify
    (inconclusive count, a root missed, NaN input) take :func:`_two_pass`. Returns roots, status
    and the number of systems that fell back; None inside ``jit``/``vmap`` (values unknown)."""
    n = A.shape[-1]
    s, ok, cert = _certified_cached(A, Ah, h, num=max(num, CERT_ROOTS), N=CERT_NODES, newton=newton,
                                    samples=max(32, CERT_SAMPLES * n))
    s, ok = s[:, :num], ok[:, :num]
    cert = _concrete(cert)
    if cert is None:
        return None
    (s, ok), redone = _redo((s, ok), cert, lambda pick: _two_pass(A[pick], Ah[pick], h[pick], num, newton, 1))
    return s, ok, redone


@partial(jax.jit, static_argnames=("num", "N", "newton", "depth"))
def _roots_batched(A, Ah, h, num, N, newton, depth=1):
    """Flat batch (B, n, n), (B, n, n), (B,) → roots (B, num), status (B, num), resolved (B,), R (B,).
    Chunked (:func:`chunked_map`): about ``CHUNK_BYTES`` of collocation matrices are live at once."""
    m = A.shape[-1] * (N + 1)
    one = lambda a, b, c: _roots_checked(a, b, c, num, N, newton, depth)
    return chunked_map(one, (A, Ah, h), chunk_size(64 * m * m))


# the program's exported-function cache (off in the library): a CLI process (``design``'s lower bounds, ``analyze``)
# traced these again every time, ~4 s of the lower bounds of a DOF design of Example 3
_first_guess_cached = cached(_first_guess)
_certified_cached = cached(_certified_batched)
_roots_cached = cached(_roots_batched)


def _padded(k: int) -> int:
    """k rounded up to 2^j·{1, 1.25, 1.5, 1.75}: few compiled batch sizes, at most 25 % padding."""
    if k <= 4:
        return k
    j = 1 << (k.bit_length() - 3)
    return -(-k // j) * j


def _pick(idx: np.ndarray):
    """The rows ``idx`` (non-empty) of a flat batch, padded to :func:`_padded` rows by repeating the first."""
    return jnp.asarray(np.concatenate([idx, np.full(_padded(idx.size) - idx.size, idx[0])]))


def _redo(outs, good, again):
    """``outs`` (arrays over a flat batch) with the rows where ``good`` (NumPy bool) is False replaced by those of
    ``again(pick)`` (the same outputs for the rows ``pick``, padded by :func:`_pick`), and how many were redone:
    the fallback of each fast path to the one it replaces."""
    bad = np.flatnonzero(~good)
    if bad.size:
        pick = _pick(bad)
        k = pick[:bad.size]
        outs = tuple(o.at[k].set(o2[:bad.size]) for o, o2 in zip(outs, again(pick)))
    return outs, bad.size


def _ladder(R, newton: int) -> np.ndarray:
    """:func:`nodes_for_scale` of each entry of R (NaN: the smallest N)."""
    ladder = np.asarray(NODE_LADDER)
    scale = np.asarray([resolved_scale(N, newton) for N in NODE_LADDER])
    i = np.searchsorted(scale, np.where(np.isnan(R), 0.0, R), side="left")
    return ladder[np.minimum(i, ladder.size - 1)]


def _run_groups(A, Ah, h, num, newton, depth, nodes, s, ok, extra=False):
    """Run :func:`_roots_batched` once per distinct N of ``nodes`` (B,) (0: skip) on the systems
    that ask for it, and write their roots and status into s, ok; with ``extra`` also return the
    resolved flags and R of the systems run (NumPy, B entries, True/NaN elsewhere)."""
    res_all, R_all = np.ones(nodes.shape, bool), np.full(nodes.shape, np.nan)
    for N in np.unique(nodes[nodes > 0]):
        idx = np.flatnonzero(nodes == N)
        pick = _pick(idx)
        s2, ok2, res2, R2 = _roots_cached(A[pick], Ah[pick], h[pick], num=num, N=int(N), newton=newton, depth=depth)
        if s2.shape[-1] < num:            # fewer collocation eigenvalues than num: −inf padding, as documented
            fill = num - s2.shape[-1]
            s2 = jnp.concatenate([s2, jnp.full(s2.shape[:-1] + (fill,), -jnp.inf + 0j, s2.dtype)], axis=-1)
            ok2 = jnp.concatenate([ok2, jnp.ones(ok2.shape[:-1] + (fill,), bool)], axis=-1)
        k = idx.size
        s, ok = s.at[pick[:k]].set(s2[:k]), ok.at[pick[:k]].set(ok2[:k])
        if extra:
            res_all[idx], R_all[idx] = _concrete(res2)[:k], _concrete(R2)[:k]   # (tracers under grad)
    return s, ok, res_all, R_all


def _two_pass(A, Ah, h, num: int, newton: int, depth: int = 1):
    """Default N on a flat batch, chosen per system. The first pass gives each system the N that
    the guess R(α₀) of :func:`_first_guess` asks for (systems grouped by N: one batched call per
    group, so a few hard systems do not make the whole batch pay for their N). A system whose
    found abscissa α is not certified as resolved (R(α) above what its N resolves) runs again with
    the N that R(α) asks for: α is at most the true abscissa, so R(α) bounds |s|·h of every root
    right of it. Inside ``jit``/``vmap`` (values unknown): one pass with :func:`nodes_for`."""
    R0 = _concrete(_first_guess_cached(*(jax.lax.stop_gradient(x) for x in (A, Ah, h)))) if A.shape[0] else None
    if R0 is None:
        N1 = nodes_for(A, Ah, h, newton) if A.shape[0] else NODE_LADDER[0]
        s, ok, _, _ = _roots_cached(A, Ah, h, num=num, N=N1, newton=newton, depth=depth)
        return s, ok
    N1 = _ladder(R0, newton)
    if A.shape[-1] < GROUP_MIN_N:
        # tiny collocation matrices: a call per group costs more than the larger N saves, so
        # the first pass is one group (the 95th percentile's N; the rest is re-run)
        fin = R0[np.isfinite(R0)]
        N1 = np.full(N1.shape, nodes_for_scale(np.quantile(fin, PASS1_QUANTILE), newton) if fin.size else NODE_LADDER[0])
    cdt = complex_dtype(A.dtype)
    s = jnp.zeros((A.shape[0], num), cdt)
    ok = jnp.zeros((A.shape[0], num), bool)
    nodes = N1.copy()
    top = NODE_LADDER[-1]
    while True:
        s, ok, res, R = _run_groups(A, Ah, h, num, newton, depth, nodes, s, ok, extra=True)
        # at least one rung up (an unsettled start, or R(α) at the edge of N's range); a system
        # that is resolved, or ran at the top of the ladder, is done
        up = np.asarray(NODE_LADDER)[np.minimum(np.searchsorted(NODE_LADDER, N1, side="right"), len(NODE_LADDER) - 1)]
        again = (nodes > 0) & ~res & ~np.isnan(R) & (N1 < top)
        if not again.any():
            return s, ok
        N2 = np.maximum(_ladder(R, newton), up)
        nodes = np.where(again, N2, 0)
        N1 = np.where(again, N2, N1)


def _prepare(A, Ah, h):
    dt = float_dtype(A, Ah, h)
    batch = batch_shape((A, 2), (Ah, 2), (h, 0))
    A = broadcast_batch(A, batch, 2, dt)
    Ah = broadcast_batch(Ah, batch, 2, dt)
    h = broadcast_batch(h, batch, 0, dt)
    if A.shape[-1] != A.shape[-2] or Ah.shape[-2:] != A.shape[-2:]:
        raise ValueError(f"Incompatible dimensions: A is {A.shape[-2:]} and Ah is {Ah.shape[-2:]}; both must be n×n")
    return A, Ah, h


def rightmost_roots(A, Ah, h, num: int = 4, *, N: int | None = None, newton: int = DEFAULT_NEWTON,
                    return_status: bool = False):
    """The ``num`` rightmost roots of det(sI − A − A_h e^{−sh}) = 0, by decreasing real part.

    Parameters
    ----------
    A, Ah : array (..., n, n)
        System and delayed-state matrices (batch axes broadcast against ``h``).
    h : array (...)
        Constant delay, ≥ 0. ``h = 0`` gives the eigenvalues of A + A_h (then at most n roots;
        the rest are −inf).
    num : int
        How many roots to return (static).
    N : int, optional
        Number of Chebyshev collocation intervals (static); the generator matrix is n(N+1) square.
        The collocation only supplies starting points; accuracy comes from the Newton polish.
        Default (None): chosen per call and verified per system. Every root with Re s ≥ α has
        |s|·h ≤ R(α) = h (‖A‖₂ + ‖A_h‖₂ e^{−α h}) (s is an eigenvalue of A + A_h e^{−sh}), and N
        intervals resolve |s|·h ≤ :func:`resolved_scale` (N) ≈ 0.9 (N − 2). A first pass gives
        each system the N its guess of R asks for (from n = 6; below, where a call per group
        costs more than it saves, the 95th percentile's N over the batch: :func:`nodes_for`), one
        batched call per N; a system is re-run, at least one rung of ``NODE_LADDER`` higher and
        at the N that R(α) asks for, while R(α) at the real part α of its ``num``-th returned root
        is above what its N resolves or one of those roots did not settle (up to 64). So, by the
        measured resolution, no root right of the returned ones is missed (up to 64 intervals:
        R ≤ 55). (:func:`spectral_abscissa` certifies only the first root, so it needs a smaller N.) Inside ``jit``/``vmap`` the values are unknown when shapes are fixed: one pass with
        ``DEFAULT_NODES`` = 10 (verified for R ≤ 7.2, not checked); there pass ``N`` sized outside
        with :func:`nodes_for` (and a margin) if R may be larger.
    newton : int
        Newton steps on the characteristic determinant (static); ``0`` returns the collocation
        eigenvalues unpolished (the status then says whether one step would move each by less
        than 1e-6·(1 + |s|)).
    return_status : bool
        Also return a boolean array (..., num): True where the Newton polish converged; where
        False the collocation eigenvalue is returned unpolished (accurate to its own error only).

    Returns
    -------
    roots : complex array (..., num)

    Notes
    -----
    Derivatives (``jax.grad``, ``jax.jvp``, batched or not) follow the implicit function theorem
    at each returned root s with status True: for the unit null vectors M(s) v = 0, u^H M(s) = 0,
    ds = u^H (dA + dA_h e^{−sh} − s A_h e^{−sh} dh) v / (u^H (I + h A_h e^{−sh}) v). No
    derivative flows through the eigenvalues of the collocation matrix or the Newton steps.
    Convention where that formula does not apply: the derivative is 0 (never NaN) for roots whose
    status is False, for −inf padding, and for multiple roots, i.e. where
    |u^H M′ v| ≤ 1e-8·(1 + h‖A_h e^{−sh}‖_F) (a defective root, where the true derivative is
    unbounded) or σ_{n−1}(M(s)) ≤ 1e-8·(1 + |s| + ‖A‖_F + ‖A_h e^{−sh}‖_F) (two or more independent
    null vectors: a semisimple multiple root, where the abscissa has only directional derivatives). At h = 0 the derivative in
    h is the one-sided derivative at h = 0⁺ of the root continuing the eigenvalue of A + A_h.

    Large batches are processed in chunks (``lax.map``, about 64 MiB of collocation matrices at
    once), so memory stays bounded.

    Accuracy (float64): 1e-12 or better on simple roots against Lambert W and a 40-interval
    reference (tests). Collocation eigenvalues with |s| > 1.02·(‖A‖₂ + ‖A_h‖₂ e^{−Re(s) h}) are
    spurious (no root lies there) and never returned: slots left without a start are −inf
    (status True), as at h = 0.
    Float32 is enough for the value and usually for the derivative: on the 200 systems of the
    gradient property test, measured relative errors ≤ 2.8e-7 (abscissa, relative to 1 + |s|)
    and ≤ 6.3e-6 (gradient, median 1.4e-7), status True throughout; near multiple roots Newton
    converges linearly and float32 loses digits first, and the status test (last step ≤
    1e-6·(1 + |s|)) sits close to float32 resolution, so a root may read unconverged (derivative
    0) there. Use float64 for 1e-8 accuracy.

    Non-symmetric ``eig`` (``jnp.linalg.eigvals`` of the collocation matrix) is the one step whose
    placement depends on the backend. On the CPU it is LAPACK ``geev`` (the path tested here). On a
    GPU, jax 0.10 lowers it to cuSOLVER ``Xgeev`` on the device when cuSOLVER ≥ 11.7.1 is present,
    and otherwise to a "hybrid" kernel that copies each matrix to the host and runs LAPACK (or
    MAGMA with ``jax_gpu_use_magma``) there: correct, but host-bound. Older jaxlib versions had no
    GPU ``eig`` and raised ``NotImplementedError``; there, put the inputs on the CPU
    (``jax.device_put(x, jax.devices("cpu")[0])``). The Newton polish and everything else run on
    any device. (The GPU paths were read from jax's source, not run: no GPU was available.)

    References
    ----------
    D. Breda, S. Maset, R. Vermiglio, "Pseudospectral differencing methods for characteristic roots
    of delay differential equations", SIAM J. Sci. Comput. 27 (2005) 482–495.
    A. L. Andrew, K.-W. E. Chu, P. Lancaster, "Derivatives of eigenvalues and eigenvectors of
    matrix functions", SIAM J. Matrix Anal. Appl. 14 (1993) 903–926 (the derivative of a simple
    eigenvalue of M(s, p), used for ds).

    Examples
    --------
    >>> import jax; jax.config.update("jax_enable_x64", True)
    >>> from jaxdelay import rightmost_roots
    >>> rightmost_roots([[[-1.0]]], [[[-2.0]]], 1.0, num=2).shape
    (1, 2)
    """
    s, ok = _rightmost(A, Ah, h, int(num), N, int(newton), int(num))
    return (s, ok) if return_status else s


def _rightmost(A, Ah, h, num: int, N, newton: int, depth: int):
    """Roots and status as :func:`rightmost_roots`; the default N certifies the first ``depth``."""
    A, Ah, h = _prepare(A, Ah, h)
    batch, n = A.shape[:-2], A.shape[-1]
    flat = (A.reshape((-1, n, n)), Ah.reshape((-1, n, n)), h.reshape(-1))
    if N is None:
        out = None
        if depth == 1 and n >= CERT_MIN_N and flat[0].shape[0] and newton > 0 and _concrete(flat[2]) is not None:
            out = _certified(*flat, num, newton)
        s, ok = _two_pass(*flat, num, newton, depth) if out is None else out[:2]
    else:
        s, ok, _, _ = _roots_cached(*flat, num=num, N=int(N), newton=newton)
    return s.reshape(batch + s.shape[-1:]), ok.reshape(batch + ok.shape[-1:])


def spectral_abscissa(A, Ah, h, *, N: int | None = None, num: int = 4, newton: int = DEFAULT_NEWTON):
    """Largest real part of the roots of det(sI − A − A_h e^{−sh}) = 0 (contract).

    Parameters
    ----------
    A, Ah : array (..., n, n)
    h : array (...), constant delay ≥ 0 (``h = 0`` means the eigenvalues of A + A_h).
    N, num, newton : static accuracy knobs, see :func:`rightmost_roots`.

    Returns
    -------
    array (...): the spectral abscissa; < 0 means exponentially stable at that constant delay.
    Differentiable (``jax.grad``, ``jax.jvp``, batched or not) where the rightmost root is simple
    and unique up to conjugation: the implicit-function derivative of its real part (see
    :func:`rightmost_roots` for the formula and for the zero-derivative convention elsewhere).

    Notes
    -----
    Accurate to about 1e-14 in float64 on simple roots (tests: Lambert W at 1e-8); float32 measured
    ~1e-7. On GPUs see :func:`rightmost_roots` (non-symmetric ``eig``).

    With the default N, from n = ``CERT_MIN_N`` = 6 and outside ``jit``/``vmap``, the abscissa is
    first taken from a cheap pass whose cost does not grow with the root bound R: a 3-interval
    collocation, Newton on its 8 rightmost eigenvalues, and an argument-principle count of the
    roots right of a line Re s = β just below the first one (det M(s) sampled on the line, the
    polished roots divided out, the arc where |s| ≥ 2(‖A‖ + ‖A_h‖e^{−βh}) closed in closed form):
    the first root is taken when the count is conclusive (every phase step ≤ π/4) and finds no
    root besides the polished ones. Every other system runs the collocation path above, so the
    answer is that path's (to rounding: both polish the same root). ``hinf_norm`` uses the same
    roots. In float32 the count certifies as often (199 and 200 of 200 bench systems at n = 8
    and 16) and the abscissa is within 9e-7 of float64's, as on the collocation path; a 1e-10
    agreement needs float64.

    Examples
    --------
    >>> import jax; jax.config.update("jax_enable_x64", True)
    >>> from jaxdelay import spectral_abscissa
    >>> float(spectral_abscissa([[-1.0]], [[0.5]], 0.0))
    -0.5
    """
    return _rightmost(A, Ah, h, int(num), N, int(newton), 1)[0].real[..., 0]
