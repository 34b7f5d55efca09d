"""H∞ norm of ẋ = A x + A_h x(t − h) + B w, z = C x + D w at a constant delay h.

‖G‖∞ = sup_ω σ_max(C (jωI − A − A_h e^{−jωh})⁻¹ B + D). The peak is searched on a logarithmic
frequency grid scaled to the system, merged with the imaginary parts of the rightmost roots (where
lightly damped resonances sit, so a sharp peak is not missed between grid points), and each of the
best local maxima is then refined by nested zooming grids (from n = 6, outside ``jit``, by a secant
search on the derivative of σ⁻² bracketed by the grid, the zoom only where it does not settle:
:func:`_refine`). The value at the refined frequency is evaluated once more with the frequency held
fixed, so ``jax.grad`` gives the envelope-theorem derivative of the peak (valid where the peak is unique).
"""
from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp

from .._aot import cached
from ._common import (batch_shape, broadcast_batch, chunk_size, chunked_map, complex_dtype, float_dtype,
                      frequency_grid, local_maxima)
from ._roots import DEFAULT_NEWTON, _concrete, _redo, _rightmost
from ._linalg import sigma_max as largest_sv, solve as small_solve
from . import lapack

GRID = 160         # logarithmic grid points
DECADES = (-3.0, 2.0)
CANDIDATES = 3     # local maxima refined
ROUNDS = 10        # zoom rounds per candidate
ZOOM = 9           # points per zoom round (bracket shrinks by (ZOOM+1)/2 per round)
ROOTS = 6          # rightmost roots whose frequencies join the grid
REFINE_MIN_N = 6   # from this n (outside jit) the zoom is replaced by a secant search on dσ/dω (the solves dominate)
SECANT = 8         # secant (Illinois) steps per candidate of that search
HARMLESS = 0.5     # an unsettled candidate this far below a settled peak on the grid is left out
SECANT_TOL = 1e-8  # its last step relative to ω: converged (the value is then right to ~(1e-8 ω/width)²)


def sigma_max(A, Ah, B, C, D, h, w):
    """σ_max of the frequency response at real frequencies ``w`` (k,), one system (unbatched)."""
    cdt = complex_dtype(A.dtype)
    n = A.shape[-1]
    s = (1j * w).astype(cdt)
    M = s[:, None, None] * jnp.eye(n, dtype=cdt) - A.astype(cdt) - Ah.astype(cdt) * jnp.exp(-s * h)[:, None, None]
    X = small_solve(M, B.astype(cdt))
    H = C.astype(cdt) @ X + D.astype(cdt)
    return largest_sv(H)


def _peak_one(A, Ah, B, C, D, h, roots, grid, candidates, rounds, zoom):
    fdt = A.dtype
    alpha = roots.real[0]
    scale = 1.0 + jnp.linalg.norm(A) + jnp.linalg.norm(Ah)
    sg = jax.lax.stop_gradient
    base = sg(scale) * jnp.logspace(DECADES[0], DECADES[1], grid, dtype=fdt)
    w = frequency_grid(base, jnp.abs(sg(roots).imag))
    A_, Ah_, B_, C_, D_, h_ = (sg(x) for x in (A, Ah, B, C, D, h))
    f = lambda ww: sigma_max(A_, Ah_, B_, C_, D_, h_, ww)
    vals = f(w)
    vals = jnp.where(jnp.isfinite(vals), vals, -1.0)
    localmax = local_maxima(vals)
    _, idx = jax.lax.top_k(jnp.where(localmax, vals, -2.0), candidates)
    lo = w[jnp.maximum(idx - 1, 0)]
    hi = w[jnp.minimum(idx + 1, w.shape[0] - 1)]
    t = jnp.linspace(0.0, 1.0, zoom + 2, dtype=fdt)

    def zoom_round(carry, _):
        lo, hi, best_w, best_v = carry
        pts = lo[:, None] + (hi - lo)[:, None] * t[None, :]           # (c, zoom+2)
        v = f(pts.reshape(-1)).reshape(pts.shape)
        v = jnp.where(jnp.isfinite(v), v, -1.0)
        b = jnp.argmax(v, axis=1)
        bw = jnp.take_along_axis(pts, b[:, None], 1)[:, 0]
        bv = jnp.take_along_axis(v, b[:, None], 1)[:, 0]
        nlo = jnp.take_along_axis(pts, jnp.maximum(b - 1, 0)[:, None], 1)[:, 0]
        nhi = jnp.take_along_axis(pts, jnp.minimum(b + 1, zoom + 1)[:, None], 1)[:, 0]
        better = bv > best_v
        return (nlo, nhi, jnp.where(better, bw, best_w), jnp.where(better, bv, best_v)), None

    init = (lo, hi, w[idx], vals[idx])
    (_, _, bw, bv), _ = jax.lax.scan(zoom_round, init, None, length=rounds)
    w_star = sg(bw[jnp.argmax(bv)])
    # The peak value, differentiable in the matrices and h at the (fixed) peak frequency.
    peak = sigma_max(A, Ah, B, C, D, h, w_star[None])[0]
    # ω → ∞ limit: σ_max(D).
    Dinf = sigma_max(-jnp.eye(A.shape[-1], dtype=fdt), jnp.zeros_like(Ah), jnp.zeros_like(B), jnp.zeros_like(C), D, 0.0, jnp.ones((1,), fdt))[0]
    peak = jnp.maximum(peak, Dinf)
    return jnp.where(alpha < 0, peak, jnp.inf), alpha, w_star


@partial(jax.jit, static_argnames=("grid", "candidates", "rounds", "zoom"))
def _hinf_batched(A, Ah, B, C, D, h, roots, grid, candidates, rounds, zoom):
    batch = A.shape[:-2]
    flat = lambda x, k: x.reshape((-1,) + x.shape[x.ndim - k:])
    args = (flat(A, 2), flat(Ah, 2), flat(B, 2), flat(C, 2), flat(D, 2), h.reshape(-1), flat(roots, 1))
    n = A.shape[-1]
    per_item = 16 * (grid + roots.shape[-1] + 1) * n * (n + B.shape[-1]) * 4     # resolvent stacks of the grid
    one = lambda *x: _peak_one(*x, grid, candidates, rounds, zoom)
    g, a, w = chunked_map(one, args, chunk_size(per_item))
    return g.reshape(batch), a.reshape(batch), w.reshape(batch)


def _top_pair(H):
    """Largest singular value σ of a stack H (k, r, q) and unit vectors u (k, r), v (k, q) with H v = σ u."""
    r, q = H.shape[-2:]
    if q == 1 or r == 1:
        h = H[..., 0] if q == 1 else jnp.conj(H[..., 0, :])
        sig = jnp.sqrt(jnp.sum(h.real ** 2 + h.imag ** 2, axis=-1))
        unit = h / jnp.where(sig > 0, sig, 1.0)[..., None]
        one = jnp.ones(H.shape[:-2] + (1,), H.dtype)
        return (unit, sig, one) if q == 1 else (one, sig, unit)
    lam, V = lapack.call(jnp.linalg.eigh, jnp.conj(jnp.swapaxes(H, -1, -2)) @ H)
    v = V[..., :, -1]
    sig = jnp.sqrt(jnp.maximum(lam[..., -1], 0.0))
    u = jnp.einsum("krq,kq->kr", H, v) / jnp.where(sig > 0, sig, 1.0)[..., None]
    return u, sig, v


def _slope(A, Ah, B, C, D, h, w):
    """σ_max and dσ_max/dω at real frequencies w (k,), one system (no derivative in the data).

    dσ/dω = Re(uᴴ H′ v) for the top singular pair (u, v) of H = C M⁻¹ B + D, with
    H′ = −C M⁻¹ M′ M⁻¹ B and M′ = ∂M/∂ω = j (I + h A_h e^{−jωh}). With X = M⁻¹ B and Y = M⁻ᴴ Cᴴ,
    uᴴ H′ v = −(Y u)ᴴ M′ (X v): M and Mᴴ are solved in one stacked call, independent of each other.
    """
    cdt = complex_dtype(A.dtype)
    n, q, r = A.shape[-1], B.shape[-1], C.shape[-2]
    k = w.shape[0]
    s = (1j * w).astype(cdt)
    I = jnp.eye(n, dtype=cdt)
    Ahe = Ah.astype(cdt) * jnp.exp(-s * h)[:, None, None]
    M = s[:, None, None] * I - A.astype(cdt) - Ahe
    Mp = 1j * (I + h * Ahe)
    m = max(q, r)
    pad = lambda R: jnp.broadcast_to(jnp.pad(R, ((0, 0), (0, m - R.shape[-1]))), (k, n, m))
    rhs = jnp.concatenate([pad(B.astype(cdt)), pad(jnp.conj(C.astype(cdt)).T)])
    Z = small_solve(jnp.concatenate([M, jnp.conj(jnp.swapaxes(M, -1, -2))]), rhs)
    X, Y = Z[:k, :, :q], Z[k:, :, :r]
    u, sig, v = _top_pair(C.astype(cdt) @ X + D.astype(cdt))
    yu, xv = jnp.einsum("kir,kr->ki", Y, u), jnp.einsum("kiq,kq->ki", X, v)
    return sig, -jnp.einsum("ki,kij,kj->k", jnp.conj(yu), Mp, xv).real


def _refine(f, w, idx, v0):
    """Peaks bracketed by the grid points around w[idx] (c,), refined by a secant search on dσ/dω.

    ``f(x) -> (σ, dσ/dω)`` at frequencies x (k,). The three grid points w[idx − 1], w[idx], w[idx + 1]
    (σ at w[idx] is the largest) give the bracket: [w[idx], w[idx + 1]] where σ rises at w[idx] and
    falls at w[idx + 1], [w[idx − 1], w[idx]] where it rises at w[idx − 1] and falls at w[idx], so the
    search cannot leave the peak's interval. At ω = 0 (where dσ/dω = 0 by symmetry) the left point is
    10⁻³ w[1]: σ falling there means the peak is at ω = 0. The search is regula falsi with the Illinois
    rule on φ′ = −σ′/σ³, the derivative of σ⁻²: near a resonance σ⁻² ≈ |jω − s_r|²/|R|² is
    quadratic, so φ′ is nearly linear across the bracket even when the peak is much narrower than the
    grid step (σ′ itself is not, and stalls regula falsi). Returns the best (ω, σ) seen per candidate
    and whether its search settled (a bracket, and a last step ≤ ``SECANT_TOL`` ω, 50 ε ω in a dtype
    where that is larger); candidates at
    the grid's top end, without a sign bracket or not settled are not, nor any non-finite value.
    """
    G = w.shape[0]
    at0, top = idx == 0, idx == G - 1
    i = jnp.clip(idx, 1, G - 2)
    eps = 1e-3 * w[1]
    pl = jnp.where(at0, eps, w[i - 1])
    pm = jnp.where(at0, eps, w[i])
    pr = jnp.where(at0, w[1], w[i + 1])
    c = idx.shape[0]
    sv, dv = f(jnp.concatenate([pl, pm, pr]))
    g = -dv / sv ** 3
    gl, gm, gr = g[:c], g[c:2 * c], g[2 * c:]
    right = gm <= 0                                  # σ rises at the middle point: the peak is right of it
    a, b = jnp.where(right, pm, pl), jnp.where(right, pr, pm)
    ga, gb = jnp.where(right, gm, gl), jnp.where(right, gr, gm)
    skip = v0 <= -1.0                                # not a local maximum (fewer than ``candidates``)
    at_zero = at0 & (gm > 0)                         # σ falls from ω = 0: the peak is σ(0)
    bracket = (ga < 0) & (gb > 0) & jnp.isfinite(ga) & jnp.isfinite(gb)
    live = bracket & ~skip & ~at_zero & ~top
    w0 = jnp.where(at0, 0.0, w[idx])

    def step(carry, _):
        a, ga, b, gb, side, x, bw, bv, moved = carry
        xn = b - gb * (b - a) / (gb - ga)
        xn = jnp.where(jnp.isfinite(xn) & (xn >= a) & (xn <= b), xn, 0.5 * (a + b))
        xn = jnp.where(live, xn, x)
        sn, dn = f(xn)
        gn = -dn / sn ** 3
        up = gn > 0
        a2, ga2 = jnp.where(up, a, xn), jnp.where(up, jnp.where(side > 0, 0.5 * ga, ga), gn)
        b2, gb2 = jnp.where(up, xn, b), jnp.where(up, gn, jnp.where(side < 0, 0.5 * gb, gb))
        better = live & (sn > bv)
        return (a2, ga2, b2, gb2, jnp.where(up, 1, -1).astype(side.dtype), xn, jnp.where(better, xn, bw), jnp.where(better, sn, bv),
                jnp.abs(xn - x)), jnp.isfinite(gn)

    init = (a, ga, b, gb, jnp.zeros(c, jnp.int32), w0, w0, v0, jnp.full(c, jnp.inf, w.dtype))
    (a, ga, b, gb, _, x, bw, bv, moved), fin = jax.lax.scan(step, init, None, length=SECANT)
    tol = max(SECANT_TOL, 50 * float(jnp.finfo(w.dtype).eps))     # float32: 6e-6 (its σ is good to ~1e-6)
    settled = (moved <= tol * x) | (b - a <= tol * x)
    ok = skip | at_zero | (live & settled & jnp.all(fin, axis=0) & jnp.isfinite(bv))
    return bw, bv, ok


def _peak_refined(A, Ah, B, C, D, h, roots, grid, candidates):
    """:func:`_peak_one` with the zoom replaced by :func:`_refine`; also whether every search settled."""
    fdt = A.dtype
    alpha = roots.real[0]
    sg = jax.lax.stop_gradient
    A_, Ah_, B_, C_, D_, h_ = (sg(x) for x in (A, Ah, B, C, D, h))
    scale = 1.0 + jnp.linalg.norm(A_) + jnp.linalg.norm(Ah_)
    w = frequency_grid(scale * jnp.logspace(DECADES[0], DECADES[1], grid, dtype=fdt), jnp.abs(sg(roots).imag))
    vals = sigma_max(A_, Ah_, B_, C_, D_, h_, w)
    finite = jnp.all(jnp.isfinite(vals))
    vals = jnp.where(jnp.isfinite(vals), vals, -1.0)
    v0, idx = jax.lax.top_k(jnp.where(local_maxima(vals), vals, -2.0), candidates)
    bw, bv, ok = _refine(lambda x: _slope(A_, Ah_, B_, C_, D_, h_, x), w, idx, v0)
    # an unsettled candidate at most half as high on the grid as a settled peak cannot decide the norm
    # (high-frequency ripple around σ(D), where the derivative's sign is rounding)
    ok = ok | (v0 <= HARMLESS * jnp.max(jnp.where(ok, bv, -jnp.inf)))
    w_star = sg(bw[jnp.argmax(bv)])
    peak = sigma_max(A, Ah, B, C, D, h, w_star[None])[0]
    peak = jnp.maximum(peak, largest_sv(D.astype(complex_dtype(fdt))[None])[0])     # ω → ∞: σ_max(D)
    stable = alpha < 0
    return jnp.where(stable, peak, jnp.inf), alpha, w_star, jnp.isfinite(alpha) & (~stable | (finite & jnp.all(ok)))


@partial(jax.jit, static_argnames=("grid", "candidates"))
def _refined_batched(A, Ah, B, C, D, h, roots, grid, candidates):
    """Flat batch → norm, abscissa, peak frequency and settled (B,) of :func:`_peak_refined`."""
    n = A.shape[-1]
    per_item = 16 * (grid + roots.shape[-1] + 1) * n * (n + B.shape[-1]) * 4
    one = lambda *x: _peak_refined(*x, grid, candidates)
    return chunked_map(one, (A, Ah, B, C, D, h, roots), chunk_size(per_item))


_hinf_cached = cached(_hinf_batched)   # the program's exported-function cache (off in the library)
_refined_cached = cached(_refined_batched)


def _prepare(A, Ah, B, C, D, h):
    dt = float_dtype(A, Ah, B, C, D, h)
    batch = batch_shape((A, 2), (Ah, 2), (B, 2), (C, 2), (D, 2), (h, 0))
    A, Ah, B, C, D = (broadcast_batch(x, batch, 2, dt) for x in (A, Ah, B, C, D))
    h = broadcast_batch(h, batch, 0, dt)
    n, q, r = A.shape[-1], B.shape[-1], C.shape[-2]
    for name, M, shp in (("A", A, (n, n)), ("Ah", Ah, (n, n)), ("B", B, (n, q)), ("C", C, (r, n)), ("D", D, (r, q))):
        if M.shape[-2:] != shp:
            raise ValueError(f"Incompatible dimensions of {name} matrix; expected {shp} but found {M.shape[-2:]}")
    return A, Ah, B, C, D, h


def hinf_norm(A, Ah, B, C, D, h, *, grid: int = GRID, candidates: int = CANDIDATES, rounds: int = ROUNDS,
              zoom: int = ZOOM, N: int | None = None, return_details: bool = False):
    """H∞ norm of the delay system at constant delay ``h`` (contract); ``inf`` where not stable.

    sup over ω ≥ 0 of σ_max(C (jωI − A − A_h e^{−jωh})⁻¹ B + D).

    Parameters
    ----------
    A, Ah : array (..., n, n);  B : (..., n, q);  C : (..., r, n);  D : (..., r, q)
    h : array (...), constant delay ≥ 0. Batch axes broadcast.
    grid, candidates, rounds, zoom : static search knobs: logarithmic grid size over
        [1e-3, 1e2]·(1 + ‖A‖_F + ‖A_h‖_F), number of local maxima refined, zoom rounds and points
        per round (each round shrinks the bracket by (zoom+1)/2). From n = 6 outside ``jit``/``vmap``
        the zoom runs only for the systems whose secant search (Notes) does not settle.
    N : collocation size of the root finder (see :func:`rightmost_roots`). Default (None): chosen
        from the data and verified per system, as :func:`rightmost_roots` does (two passes; inside
        ``jit``/``vmap`` one pass with its ``DEFAULT_NODES``). The stability decision (norm ``inf``)
        rests on these roots.
    return_details : also return the spectral abscissa and the peak frequency.

    Returns
    -------
    array (...): the norm, ``inf`` where the spectral abscissa is ≥ 0. With ``return_details``,
    ``(norm, abscissa, omega_peak)``.

    Notes
    -----
    A grid search: a lower bound on the true supremum that is accurate to 1e-6 relative (checked
    against dense-grid references) when the peak lies in the searched band or at a root
    frequency, which covers lightly damped resonances; the ω → ∞ limit σ_max(D) is included.
    Large batches are processed in chunks (``lax.map``), so memory stays bounded.
    ``jax.grad`` differentiates the value at the peak frequency (the envelope theorem), correct
    where the peak is unique. Float32 measured ~1e-6 relative on the test systems: use float64
    when the 1e-6 accuracy matters (sharp resonances lose digits in float32).
    On GPUs, see :func:`rightmost_roots` about non-symmetric ``eig``.

    From n = ``REFINE_MIN_N`` = 6, outside ``jit``/``vmap`` (where the values are known), each grid
    maximum is refined by a secant search instead of the zoom: regula falsi (Illinois) on the
    derivative of σ⁻², bracketed by the neighbouring grid points, with dσ/dω = Re(uᴴ H′(jω) v) from
    one stacked solve of M and Mᴴ (22 solves a candidate instead of the zoom's 110). A system where
    a search finds no sign bracket or does not settle to 1e-8·ω in 8 steps runs the zoom instead
    (a candidate at most half as high on the grid as a settled peak is left out of that test). On
    1260 random systems of order 2–16 (one to three inputs and outputs) the two agree to 1e-8
    relative (``tests/test_batched_hinf_search.py``, ``-m slow``), and on closed forms to 1e-10.
    """
    A, Ah, B, C, D, h = _prepare(A, Ah, B, C, D, h)
    # only the rightmost root decides (stability); the others place grid points, so depth 1
    roots = jax.lax.stop_gradient(_rightmost(A, Ah, h, ROOTS, None if N is None else int(N), DEFAULT_NEWTON, 1)[0])
    knobs = {"grid": int(grid), "candidates": int(candidates), "rounds": int(rounds), "zoom": int(zoom)}
    traced = any(isinstance(x, jax.core.Tracer) for x in (A, Ah, B, C, D, h, roots))
    if traced or A.shape[-1] < REFINE_MIN_N or A.size == 0:
        g, a, w = _hinf_cached(A, Ah, B, C, D, h, roots, **knobs)
    else:
        g, a, w = _searched(A, Ah, B, C, D, h, roots, knobs)
    return (g, a, w) if return_details else g


def _searched(A, Ah, B, C, D, h, roots, knobs):
    """:func:`_hinf_batched`'s results by the secant search of :func:`_peak_refined`; the systems whose
    search did not settle run the zoom of :func:`_hinf_batched` instead."""
    batch = A.shape[:-2]
    flat = lambda x, k: x.reshape((-1,) + x.shape[x.ndim - k:])
    args = [flat(A, 2), flat(Ah, 2), flat(B, 2), flat(C, 2), flat(D, 2), h.reshape(-1), flat(roots, 1)]
    g, a, w, ok = _refined_cached(*args, grid=knobs["grid"], candidates=knobs["candidates"])
    (g, a, w), _ = _redo((g, a, w), _concrete(ok), lambda pick: _hinf_cached(*(x[pick] for x in args), **knobs))
    return g.reshape(batch), a.reshape(batch), w.reshape(batch)
