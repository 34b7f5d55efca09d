"""H∞ norms of ẋ = A x + A_h x(t − h) + B w, z = C x + D w over a range of constant delays, fused.

:func:`hinf_norm` treats each delay on its own: a collocation eigenproblem for the rightmost roots
(stability, and the resonance frequencies that join its grid), then a grid and zooms. Over a range
of delays h_1 … h_H that is H eigenproblems per system. Here one delay margin (one n²×n² eigenproblem,
:func:`delay_margin`) decides stability on every [0, h_k] at once, and one frequency grid serves
every delay: jωI − A is formed once per frequency, and all H × grid small n×n solves run as one
elementwise batch. The grid is logarithmic, scaled to the system, and merged with the frequencies
where the loop can resonate: the crossing frequency at the margin (where the rightmost root is as
h approaches it) and the eigenfrequencies of A + A_h (h = 0). Only the best local maxima of each
delay are then refined by nested zooming grids (not every local maximum).
"""
from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

from .._aot import cached
from ._common import (batch_shape, broadcast_batch, chunk_size, chunked_map, complex_dtype, float_dtype,
                      frequency_grid, local_maxima)
from ._hinf import DECADES, GRID, ROUNDS, ZOOM
from ._linalg import sigma_max as largest_sv, solve as small_solve
from ._margin import DEFAULT_NEWTON, _margin_one, delay_margin

CANDIDATES = 2     # local maxima refined per delay
ROW_DELAYS = 4     # delays per row of range_rows' program: the start search's H∞ screen uses 4
ROW_BLOCK = 64     # rows per call of range_rows' program
ROWS_MAX_N = 8     # range_rows' one program serves plants up to this order (above: range_details' shapes)


def _sigma(E, Ah, B, C, D, w, h):
    """σ_max at (w, h) pairs of equal shape (...), with E = jωI − A already formed for each w."""
    cdt = E.dtype
    e = jnp.exp(-1j * w * h).astype(cdt)[..., None, None]
    X = small_solve(E - Ah.astype(cdt) * e, B.astype(cdt))
    return largest_sv(C.astype(cdt) @ X + D.astype(cdt))


def _resolvent_base(A, w):
    cdt = complex_dtype(A.dtype)
    n = A.shape[-1]
    return (1j * w).astype(cdt)[..., None, None] * jnp.eye(n, dtype=cdt) - A.astype(cdt)


def _grid(A, Ah, omega_c, ev0, grid):
    scale = 1.0 + jnp.linalg.norm(A) + jnp.linalg.norm(Ah)
    base = scale * jnp.logspace(DECADES[0], DECADES[1], grid, dtype=A.dtype)
    return frequency_grid(base, jnp.concatenate([jnp.abs(ev0.imag), omega_c[None]]).astype(A.dtype))


def _zoom(f, lo, hi, w0, v0, rounds, zoom):
    """Nested grids of ``zoom`` inner points on brackets [lo, hi] (any shape): best (w, v) found."""
    t = jnp.linspace(0.0, 1.0, zoom + 2, dtype=lo.dtype)

    def round_(carry, _):
        lo, hi, bw, bv = carry
        pts = lo[..., None] + (hi - lo)[..., None] * t
        v = f(pts)
        v = jnp.where(jnp.isfinite(v), v, -1.0)
        b = jnp.argmax(v, axis=-1)[..., None]
        take = lambda x, i: jnp.take_along_axis(x, i, -1)[..., 0]
        nw, nv = take(pts, b), take(v, b)
        better = nv > bv
        lo, hi = take(pts, jnp.maximum(b - 1, 0)), take(pts, jnp.minimum(b + 1, zoom + 1))
        return (lo, hi, jnp.where(better, nw, bw), jnp.where(better, nv, bv)), None

    (_, _, bw, bv), _ = jax.lax.scan(round_, (lo, hi, w0, v0), None, length=rounds)
    return bw, bv


def _range_one(A, Ah, B, C, D, delays, grid, candidates, rounds, zoom, newton):
    """Norms (H,), margin, ω of the crossing, peak frequencies (H,) of one system (unbatched)."""
    margin, omega_c, confirmed, ev0 = _margin_one(A, Ah, newton)
    norms, w_star = _norms_one(A, Ah, B, C, D, delays, margin, omega_c, ev0, grid, candidates, rounds, zoom)
    return norms, margin, omega_c, w_star, confirmed


def _norms_one(A, Ah, B, C, D, delays, margin, omega_c, ev0, grid, candidates, rounds, zoom):
    """Norms (H,) and peak frequencies (H,) of one system, given its delay margin, the crossing
    frequency and the eigenvalues of A + A_h (:func:`_margin_one`)."""
    sg = jax.lax.stop_gradient
    A_, Ah_, B_, C_, D_, h_ = (sg(x) for x in (A, Ah, B, C, D, delays))
    w = _grid(A_, Ah_, omega_c, ev0, grid)                                  # (G,)
    E = _resolvent_base(A_, w)                                              # (G, n, n), shared
    vals = _sigma(E[None], Ah_, B_, C_, D_, w[None, :], h_[:, None])       # (H, G)
    vals = jnp.where(jnp.isfinite(vals), vals, -1.0)
    local = local_maxima(vals)
    v0, idx = jax.lax.top_k(jnp.where(local, vals, -2.0), candidates)     # (H, c)
    lo, hi = w[jnp.maximum(idx - 1, 0)], w[jnp.minimum(idx + 1, w.shape[0] - 1)]
    f = lambda pts: _sigma(_resolvent_base(A_, pts), Ah_, B_, C_, D_, pts, h_[:, None, None])
    bw, bv = _zoom(f, lo, hi, w[idx], v0, rounds, zoom)
    k = jnp.argmax(bv, axis=1)
    w_star = sg(jnp.take_along_axis(bw, k[:, None], 1)[:, 0])              # (H,)
    # the peak value, differentiable in the matrices and delays at the (fixed) peak frequency
    peak = _sigma(_resolvent_base(A, w_star), Ah, B, C, D, w_star, delays)
    peak = jnp.maximum(peak, largest_sv(D))                                 # ω → ∞: σ_max(D)
    stable = delays < margin
    norms = jnp.where(stable, peak, jnp.inf)
    return jnp.where(jnp.isnan(margin), jnp.nan, norms), w_star


@partial(jax.jit, static_argnames=("grid", "candidates", "rounds", "zoom", "newton", "chunk"))
def _range_batched(A, Ah, B, C, D, delays, grid, candidates, rounds, zoom, newton, chunk):
    batch = A.shape[:-2]
    flat = lambda x, k: x.reshape((-1,) + x.shape[x.ndim - k:])
    args = (flat(A, 2), flat(Ah, 2), flat(B, 2), flat(C, 2), flat(D, 2), flat(delays, 1))
    one = lambda *x: _range_one(*x, grid, candidates, rounds, zoom, newton)
    g, m, wc, ws, ok = chunked_map(one, args, chunk)
    H = delays.shape[-1]
    return g.reshape(batch + (H,)), m.reshape(batch), wc.reshape(batch), ws.reshape(batch + (H,)), ok.reshape(batch)


_range_cached = cached(_range_batched)   # the program's exported-function cache (off in the library)


def _prepare(A, Ah, B, C, D, delays):
    dt = float_dtype(A, Ah, B, C, D, delays)
    delays = jnp.asarray(delays, dt)
    if delays.ndim == 0:
        delays = delays[None]
    batch = batch_shape((A, 2), (Ah, 2), (B, 2), (C, 2), (D, 2), (delays, 1))
    A, Ah, B, C, D = (broadcast_batch(x, batch, 2, dt) for x in (A, Ah, B, C, D))
    delays = broadcast_batch(delays, batch, 1, dt)
    n, q, r = A.shape[-1], B.shape[-1], C.shape[-2]
    for name, M, shp in (("A", A, (n, n)), ("Ah", Ah, (n, n)), ("B", B, (n, q)), ("C", C, (r, n)), ("D", D, (r, q))):
        if M.shape[-2:] != shp:
            raise ValueError(f"Incompatible dimensions of {name} matrix; expected {shp} but found {M.shape[-2:]}")
    return A, Ah, B, C, D, delays


def hinf_norm_range(A, Ah, B, C, D, delays, *, grid: int = GRID, candidates: int = CANDIDATES, rounds: int = ROUNDS,
                    zoom: int = ZOOM, newton: int = DEFAULT_NEWTON, chunk: int | None = None,
                    return_details: bool = False):
    """H∞ norm at each constant delay of a range, ``inf`` from the first delay the loop is not stable.

    Parameters
    ----------
    A, Ah : array (..., n, n);  B : (..., n, q);  C : (..., r, n);  D : (..., r, q)
    delays : array (..., H)
        Constant delays ≥ 0 (a scalar counts as H = 1); the same H delays serve one system.
    grid, candidates, rounds, zoom : static search knobs: logarithmic grid size over
        [1e-3, 1e2]·(1 + ‖A‖_F + ‖A_h‖_F), local maxima refined per delay, zoom rounds and points
        per round (each round shrinks the bracket by (zoom+1)/2).
    newton : Newton steps of the delay margin (see :func:`delay_margin`).
    chunk : systems per vectorised chunk (static). Large batches run chunk after chunk
        (``lax.map``), so memory is bounded by one chunk's work arrays; the default sizes the chunk
        from n, q, r, H and the grid (about 64 MiB of work arrays).
    return_details : also return the delay margin (...), the crossing frequency (...) and the peak
        frequency at each delay (..., H).

    Returns
    -------
    array (..., H): sup over ω ≥ 0 of σ_max(C (jωI − A − A_h e^{−jωh_k})⁻¹ B + D) where the loop is
    stable at every constant delay in [0, h_k] (h_k below the delay margin), ``inf`` elsewhere
    (unlike :func:`hinf_norm`, which looks at h_k alone: a loop can regain stability at larger
    delays). NaN for non-finite inputs.

    Notes
    -----
    Every value is σ_max at some frequency, so it never exceeds the true norm: a lower bound,
    accurate to 1e-6 relative against dense-grid references on the test systems. A resonance
    sharper than the grid spacing (7.5 %, damping below about 2 %) at a delay far from the margin
    can be underestimated when it is not among its delay's best grid maxima. ``jax.grad``
    differentiates the value at the peak frequency (envelope theorem) where the peak is unique.
    Float64 needed for the delay margin's eigenvalue classification; see :func:`delay_margin`.
    """
    g, m, wc, ws, _ = range_details(A, Ah, B, C, D, delays, grid=grid, candidates=candidates, rounds=rounds, zoom=zoom,
                                    newton=newton, chunk=chunk)
    return (g, m, wc, ws) if return_details else g


def range_details(A, Ah, B, C, D, delays, *, grid: int = GRID, candidates: int = CANDIDATES, rounds: int = ROUNDS,
                  zoom: int = ZOOM, newton: int = DEFAULT_NEWTON, chunk: int | None = None):
    """:func:`hinf_norm_range` with every detail: (norms, delay margin, crossing frequency, peak
    frequencies, ``confirmed`` of :func:`delay_margin`), so that a screen needs no separate
    delay-margin call (and no second compiled function)."""
    A, Ah, B, C, D, delays = _prepare(A, Ah, B, C, D, delays)
    n, q, r, H = A.shape[-1], B.shape[-1], C.shape[-2], delays.shape[-1]
    work = 16 * H * (grid + n + 2 + candidates * (zoom + 2)) * n * (n + q + r) * 3
    chunk = int(chunk) if chunk else chunk_size(max(work, 16 * n ** 4))
    return _range_cached(A, Ah, B, C, D, delays, grid=int(grid), candidates=int(candidates), rounds=int(rounds),
                         zoom=int(zoom), newton=int(newton), chunk=chunk)



@partial(jax.jit, static_argnames=("grid", "candidates", "rounds", "zoom", "newton"))
def _rows_batched(A, Ah, B, C, D, delays, norms, grid, candidates, rounds, zoom, newton):
    """:func:`range_rows`' program: a block of rows (R, …), each one system and ``ROW_DELAYS`` delays;
    the norms are computed only where the scalar ``norms`` is true (the margins always)."""
    m, wc, ok, ev0 = jax.vmap(lambda a, b: _margin_one(a, b, newton))(A, Ah)

    def with_norms(_):
        one = lambda *x: _norms_one(*x, grid, candidates, rounds, zoom)
        return jax.vmap(one)(A, Ah, B, C, D, delays, m, wc, ev0)

    def without(_):
        return jnp.full(delays.shape, jnp.nan, m.dtype), jnp.full(delays.shape, jnp.nan, m.dtype)

    g, ws = jax.lax.cond(norms, with_norms, without, None)
    return g, m, wc, ws, ok


_rows_cached = cached(_rows_batched)   # the program's exported-function cache (off in the library)


def range_rows(A, Ah, B, C, D, delays, *, norms: bool = True, grid: int = GRID, candidates: int = CANDIDATES,
               rounds: int = ROUNDS, zoom: int = ZOOM, newton: int = DEFAULT_NEWTON):
    """:func:`range_details` (or, with ``norms=False``, only the delay margins) by one compiled program per
    plant shape, whatever the batch and the number of delays: the screens of the start search (1024 gains
    without norms, 64 gains × 4 delays), the designed loop's norm (21 delays) and the fixed-gain sweep
    screen then share one program instead of compiling one each (each costs seconds of XLA compilation:
    most of a design sweep's first run in a fresh install).

    Each system's delays are cut into rows of :data:`ROW_DELAYS` (the last delay repeated to fill the
    last row; every delay's norm depends on its system and that delay only, so the values are the same
    as :func:`range_details`'), and the rows run in blocks of :data:`ROW_BLOCK` (the last block filled
    with copies of the last row). A system of H delays computes its delay margin ⌈H/4⌉ times, so
    only plants up to :data:`ROWS_MAX_N` states take this path; larger ones, empty batches and traced
    arguments (``jax.jit``, ``jax.grad`` of a caller) go to :func:`range_details` /
    :func:`~jaxdelay.delay_margin` unchanged.

    Parameters
    ----------
    A, Ah, B, C, D, delays
        As :func:`hinf_norm_range`.
    norms : bool
        Compute the norms and peak frequencies; otherwise they are None and ``delays`` is not used.
    grid, candidates, rounds, zoom, newton
        As :func:`hinf_norm_range`.

    Returns
    -------
    tuple
        (norms (..., H), margin (...), crossing frequency (...), peak frequencies (..., H), confirmed (...)):
        NumPy arrays on the shared path, as :func:`range_details` returns them otherwise.
    """
    knobs = dict(grid=int(grid), candidates=int(candidates), rounds=int(rounds), zoom=int(zoom), newton=int(newton))
    traced = any(isinstance(x, jax.core.Tracer) for x in (A, Ah, B, C, D, delays))
    if traced or np.shape(A)[-1] > ROWS_MAX_N:
        return _direct(A, Ah, B, C, D, delays, norms, knobs)
    A, Ah, B, C, D, delays = _prepare(A, Ah, B, C, D, delays)
    batch, H = A.shape[:-2], delays.shape[-1]
    S = int(np.prod(batch, dtype=int))
    if S == 0 or H == 0:
        return _direct(A, Ah, B, C, D, delays, norms, knobs)
    flat = lambda x, k: np.asarray(x).reshape((S,) + x.shape[x.ndim - k:])
    mats = [flat(M, 2) for M in (A, Ah, B, C, D)]
    if norms:
        k = -(-H // ROW_DELAYS)
        d = flat(delays, 1)
        d = np.concatenate([d, np.repeat(d[:, -1:], k * ROW_DELAYS - H, axis=1)], axis=1).reshape(S * k, ROW_DELAYS)
        mats = [np.repeat(M, k, axis=0) for M in mats]
    else:
        k, d = 1, np.zeros((S, ROW_DELAYS), mats[0].dtype)
    rows = S * k
    blocks = -(-rows // ROW_BLOCK)
    fill = blocks * ROW_BLOCK - rows
    arrays = [np.concatenate([x, np.repeat(x[-1:], fill, axis=0)]) if fill else x for x in mats + [d]]
    flag = jnp.asarray(bool(norms))
    outs = [[np.asarray(y) for y in _rows_cached(*(jnp.asarray(x[b * ROW_BLOCK:(b + 1) * ROW_BLOCK]) for x in arrays),
                                                 flag, **knobs)]
            for b in range(blocks)]
    g, m, wc, ws, ok = (np.concatenate([o[j] for o in outs])[:rows] for j in range(5))
    first = lambda x: x.reshape((S, k) + x.shape[1:])[:, 0].reshape(batch)   # the system's first row
    margin, omega, confirmed = first(m), first(wc), first(ok)
    if not norms:
        return None, margin, omega, None, confirmed
    per_delay = lambda x: x.reshape(S, k * ROW_DELAYS)[:, :H].reshape(batch + (H,))
    return per_delay(g), margin, omega, per_delay(ws), confirmed


def _direct(A, Ah, B, C, D, delays, norms, knobs):
    """:func:`range_rows`' results by :func:`range_details` (with norms) or :func:`delay_margin`."""
    if norms:
        return range_details(A, Ah, B, C, D, delays, **knobs)
    m, w, ok = delay_margin(A, Ah, newton=knobs["newton"], return_details=True)
    return None, m, w, None, ok
