"""Small dense linear algebra written as elementwise array code.

On the CPU, ``jnp.linalg.solve`` on a stack of tiny matrices calls LAPACK once per matrix; for the
2×2 and 3×3 systems of the frequency sweeps and Newton steps that call overhead dominates.
Gaussian elimination with partial pivoting, unrolled over the (static) size, is elementwise across
the batch instead, so XLA fuses and vectorises it. Complex systems are eliminated in real
arithmetic on (real, imaginary) pairs: XLA's CPU complex division and ``abs`` are several times
slower than the real operations they stand for. From n = 4 the unrolled code loses to LAPACK
(measured on one core, jax 0.10: 2-10× slower for complex 4×4 and 6×6 stacks, the op count grows as
n³ and XLA stops fusing it), so larger systems go to ``jnp.linalg.solve``.
"""
from __future__ import annotations

import jax.numpy as jnp

from . import lapack

UNROLL_MAX = 3


def _split(M, n):
    """Rows of M (..., n, k) as lists of real and imaginary arrays (..., k); imaginary None if real."""
    cplx = jnp.iscomplexobj(M)
    re = [M[..., i, :].real if cplx else M[..., i, :] for i in range(n)]
    return re, ([M[..., i, :].imag for i in range(n)] if cplx else None)


def _mul(ar, ai, br, bi):
    """(ar + i·ai)(br + i·bi) for real arrays; ai, bi None mean real."""
    if ai is None and bi is None:
        return ar * br, None
    if ai is None:
        return ar * br, ar * bi
    if bi is None:
        return ar * br, ai * br
    return ar * br - ai * bi, ar * bi + ai * br


def _inv(pr, pi):
    if pi is None:
        return 1.0 / pr, None
    d = pr * pr + pi * pi
    return pr / d, -pi / d


def _sub(xr, xi, yr, yi):
    return xr - yr, (None if xi is None and yi is None else (0 if xi is None else xi) - (0 if yi is None else yi))


def solve(M, R):
    """Solve M X = R for stacks M (..., n, n), R (..., n, k). NaN/inf (never an error) if singular."""
    n = M.shape[-1]
    if n > UNROLL_MAX:
        return lapack.solve(M, R)
    shape = jnp.broadcast_shapes(M.shape[:-2], R.shape[:-2])
    dt = jnp.result_type(M, R)
    M = jnp.broadcast_to(M, shape + M.shape[-2:]).astype(dt)
    R = jnp.broadcast_to(R, shape + R.shape[-2:]).astype(dt)
    ar, ai = _split(M, n)
    br, bi = _split(R, n)
    rows = [ar, br] + ([ai, bi] if ai is not None else [])
    mag = (lambda i, j: ar[i][..., j] ** 2 + ai[i][..., j] ** 2) if ai is not None else (lambda i, j: jnp.abs(ar[i][..., j]))
    col = lambda L, i, j: None if L is None else L[i][..., j]
    for j in range(n):
        # partial pivoting: bring the largest |a[i][j]|, i ≥ j, to row j (by selects, no gathers)
        for i in range(j + 1, n):
            sw = (mag(i, j) > mag(j, j))[..., None]
            for L in rows:
                L[j], L[i] = jnp.where(sw, L[i], L[j]), jnp.where(sw, L[j], L[i])
        qr, qi = _inv(ar[j][..., j], col(ai, j, j))
        for i in range(j + 1, n):
            fr, fi = _mul(ar[i][..., j], col(ai, i, j), qr, qi)
            fr, fi = fr[..., None], (None if fi is None else fi[..., None])
            ur, ui = _mul(fr, fi, ar[j], None if ai is None else ai[j])
            vr, vi = _mul(fr, fi, br[j], None if bi is None else bi[j])
            ar[i], ti = _sub(ar[i], None if ai is None else ai[i], ur, ui)
            if ai is not None:
                ai[i] = ti
            br[i], ti = _sub(br[i], None if bi is None else bi[i], vr, vi)
            if bi is not None:
                bi[i] = ti
    xr, xi = [None] * n, [None] * n
    for i in reversed(range(n)):
        cr, ci = br[i], (None if bi is None else bi[i])
        for k in range(i + 1, n):
            ur, ui = _mul(ar[i][..., k, None], None if ai is None else ai[i][..., k, None], xr[k], xi[k])
            cr, ci = _sub(cr, ci, ur, ui)
        qr, qi = _inv(ar[i][..., i, None], None if ai is None else ai[i][..., i, None])
        xr[i], xi[i] = _mul(cr, ci, qr, qi)
    X = jnp.stack(xr, axis=-2)
    return X if xi[0] is None else (X + 1j * jnp.stack(xi, axis=-2)).astype(dt)


def sigma_max(H):
    """Largest singular value of a stack H (..., r, q), complex or real.

    Through the smaller Gram matrix G = H^H H or H H^H: its largest eigenvalue in closed form when
    it is 1×1 or 2×2 (elementwise, fused by XLA), else ``eigvalsh`` (one LAPACK call per matrix on
    the CPU, slow for big stacks of tiny matrices). Returns 0 (not NaN) where G's eigenvalue is ≤ 0.
    """
    r, q = H.shape[-2:]
    Hc = jnp.conj(jnp.swapaxes(H, -1, -2))
    G = Hc @ H if q <= r else H @ Hc
    k = G.shape[-1]
    if k == 1:
        lam = G[..., 0, 0].real
    elif k == 2:
        a, d, b = G[..., 0, 0].real, G[..., 1, 1].real, G[..., 0, 1]
        disc = 0.25 * (a - d) ** 2 + (b.real ** 2 + b.imag ** 2)
        lam = 0.5 * (a + d) + jnp.where(disc > 0, jnp.sqrt(jnp.where(disc > 0, disc, 1.0)), 0.0)
    else:
        lam = lapack.eigvalsh(G)[..., -1]
    pos = lam > 0
    return jnp.where(pos, jnp.sqrt(jnp.where(pos, lam, 1.0)), 0.0)   # no inf·0 in the derivative at 0
