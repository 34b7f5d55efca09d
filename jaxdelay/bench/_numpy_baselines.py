"""Vectorised NumPy versions of the batched functions: the same algorithms, batched with
broadcasting and stacked LAPACK calls (``np.linalg.eigvals`` / ``solve`` on stacks), no Python loop
over points. They are the "best NumPy" baselines of ``jaxdelay bench`` and double as independent
checks of the JAX values (the bench reports the largest disagreement)."""
from __future__ import annotations

import numpy as np

from ..batched._roots import _cheb, DEFAULT_NODES, DEFAULT_NEWTON
from ..batched import _hinf as H


def generator(A, Ah, h, N=DEFAULT_NODES):
    n = A.shape[-1]
    lower = np.kron(_cheb(N)[1:], np.eye(n))
    top = np.concatenate([A, np.zeros(A.shape[:-1] + (n * (N - 1),)), Ah], axis=-1)
    low = (2.0 / h)[..., None, None] * lower
    return np.concatenate([top, low], axis=-2)


def safe_solve(M, R):
    """Stacked solve; NaN (as JAX gives) instead of LinAlgError on an exactly singular member."""
    try:
        return np.linalg.solve(M, R)
    except np.linalg.LinAlgError:
        Mf, Rf = M.reshape((-1,) + M.shape[-2:]), np.broadcast_to(R, M.shape[:-2] + R.shape[-2:]).reshape((-1,) + R.shape[-2:])
        out = np.full(Rf.shape, np.nan, dtype=np.result_type(Mf, Rf))
        for i in range(len(Mf)):
            try:
                out[i] = np.linalg.solve(Mf[i], Rf[i])
            except np.linalg.LinAlgError:
                pass
        return out.reshape(M.shape[:-2] + R.shape[-2:])


def newton_step(A, Ah, h, s):
    n = A.shape[-1]
    e = np.exp(-s * h[..., None])[..., None, None]
    M = s[..., None, None] * np.eye(n) - A[..., None, :, :] - Ah[..., None, :, :] * e
    Mp = np.eye(n) + h[..., None, None, None] * Ah[..., None, :, :] * e
    with np.errstate(all="ignore"):
        return 1.0 / np.trace(safe_solve(M, Mp), axis1=-2, axis2=-1)


def rightmost_roots(A, Ah, h, num=4, N=DEFAULT_NODES, newton=DEFAULT_NEWTON):
    """(B, n, n), (B, n, n), (B,) → (B, num) roots, sorted by decreasing real part."""
    n = A.shape[-1]
    pos = h > 0
    hs = np.where(pos, h, 1.0)
    ev = np.linalg.eigvals(generator(A, Ah, hs, N))
    idx = np.argsort(-ev.real, axis=-1)[:, :num]
    s_in = np.take_along_axis(ev, idx, -1)
    if not pos.all():
        ev0 = np.linalg.eigvals(A + Ah)
        i0 = np.argsort(-ev0.real, axis=-1)[:, :min(num, n)]
        s0 = np.full(s_in.shape, -np.inf + 0j)
        s0[:, :i0.shape[1]] = np.take_along_axis(ev0, i0, -1)
        s_in = np.where(pos[:, None], s_in, s0)
    fin = np.isfinite(s_in)
    s = np.where(fin, s_in, 0)
    s0_ = s.copy()
    last = np.zeros(s.shape)
    for _ in range(newton + 1):
        ds = newton_step(A, Ah, h, s)
        ds = np.where(np.isfinite(ds), ds, 0)
        s = s - ds
        last = np.abs(ds)
    ok = np.isfinite(s) & (np.abs(s - s0_) <= 1e-2 * (1 + np.abs(s0_))) & (last <= 1e-6 * (1 + np.abs(s)))
    s = np.where(ok, s, s0_)
    s = np.where(fin, s, s_in)
    return np.take_along_axis(s, np.argsort(-s.real, axis=-1), -1)


def spectral_abscissa(A, Ah, h):
    return rightmost_roots(A, Ah, h).real[:, 0]


def sigma_max(A, Ah, B, C, D, h, w):
    """(B,...) systems, w (B, k) → (B, k)."""
    n = A.shape[-1]
    s = 1j * w
    M = s[..., None, None] * np.eye(n) - A[:, None] - Ah[:, None] * np.exp(-s * h[:, None])[..., None, None]
    X = safe_solve(M, np.broadcast_to(B[:, None], M.shape[:2] + B.shape[-2:]))
    Hm = C[:, None] @ X + D[:, None]
    if Hm.shape[-1] == 1 or Hm.shape[-2] == 1:
        return np.sqrt((np.abs(Hm) ** 2).sum(axis=(-2, -1)))
    return np.linalg.svd(Hm, compute_uv=False)[..., 0]


def hinf_norm(A, Ah, B, C, D, h):
    """Same algorithm as :func:`jaxdelay.hinf_norm` (grid + root frequencies + zoom), in NumPy."""
    b = A.shape[0]
    roots = rightmost_roots(A, Ah, h, num=H.ROOTS)
    alpha = roots.real[:, 0]
    scale = 1.0 + np.linalg.norm(A, axis=(-2, -1)) + np.linalg.norm(Ah, axis=(-2, -1))
    base = scale[:, None] * np.logspace(H.DECADES[0], H.DECADES[1], H.GRID)[None]
    rf = np.abs(roots.imag)
    rf = np.where(np.isfinite(rf), rf, 0)
    w = np.sort(np.concatenate([np.zeros((b, 1)), base, rf], axis=1), axis=1)
    vals = sigma_max(A, Ah, B, C, D, h, w)
    vals = np.where(np.isfinite(vals), vals, -1.0)
    left = np.concatenate([np.full((b, 1), -1.0), vals[:, :-1]], 1)
    right = np.concatenate([vals[:, 1:], np.full((b, 1), -1.0)], 1)
    cand = np.where((vals >= left) & (vals >= right), vals, -2.0)
    idx = np.argsort(-cand, axis=1)[:, :H.CANDIDATES]
    lo = np.take_along_axis(w, np.maximum(idx - 1, 0), 1)
    hi = np.take_along_axis(w, np.minimum(idx + 1, w.shape[1] - 1), 1)
    best_w, best_v = np.take_along_axis(w, idx, 1), np.take_along_axis(vals, idx, 1)
    t = np.linspace(0, 1, H.ZOOM + 2)
    for _ in range(H.ROUNDS):
        pts = lo[..., None] + (hi - lo)[..., None] * t
        v = sigma_max(A, Ah, B, C, D, h, pts.reshape(b, -1)).reshape(pts.shape)
        v = np.where(np.isfinite(v), v, -1.0)
        k = np.argmax(v, axis=-1)[..., None]
        bw, bv = np.take_along_axis(pts, k, -1)[..., 0], np.take_along_axis(v, k, -1)[..., 0]
        lo = np.take_along_axis(pts, np.maximum(k - 1, 0), -1)[..., 0]
        hi = np.take_along_axis(pts, np.minimum(k + 1, H.ZOOM + 1), -1)[..., 0]
        better = bv > best_v
        best_w, best_v = np.where(better, bw, best_w), np.where(better, bv, best_v)
    peak = best_v.max(axis=1)
    peak = np.maximum(peak, np.linalg.svd(D, compute_uv=False)[:, 0])
    return np.where(alpha < 0, peak, np.inf)


def simulate_z(A, Ah, B, C, D, h, w, dt):
    """Heun with a ring buffer, vectorised over the batch; Python loop over the steps.
    A (B, n, n) constant, h (B, steps), w (B, steps, q) → z (B, steps, r)."""
    b, steps, _ = w.shape
    n = A.shape[-1]
    L = int(np.ceil(h.max() / dt)) + 2
    buf = np.zeros((L, b, n))
    x = np.zeros((b, n))
    z = np.empty((b, steps, C.shape[-2]))
    rows = np.arange(b)
    mv = lambda M, v: np.einsum("bij,bj->bi", M, v)

    def read(k, tau, xk, xn):
        tau = np.clip(tau, max(k - (L - 2), 0), k + 1.0)
        j0 = np.minimum(np.floor(tau), k)
        fr = (tau - j0)[:, None]
        j0 = j0.astype(int)
        x0 = np.where((j0 == k)[:, None], xk, buf[j0 % L, rows])
        x1 = np.where((j0 + 1 > k)[:, None], xn, buf[(j0 + 1) % L, rows])
        return x0 + fr * (x1 - x0)

    for k in range(steps):
        k1 = min(k + 1, steps - 1)
        wk, wk1 = w[:, k], w[:, k1]
        xd = read(k, k - h[:, k] / dt, x, x) if k > 0 else np.zeros_like(x)
        f1 = mv(A, x) + mv(Ah, xd) + mv(B, wk)
        xp = x + dt * f1
        tau2 = k + 1 - h[:, k1] / dt
        xd2 = np.where((tau2 <= 0)[:, None], 0.0, read(k, tau2, x, xp))
        f2 = mv(A, xp) + mv(Ah, xd2) + mv(B, wk1)
        z[:, k] = mv(C, x) + mv(D, wk)
        x = x + 0.5 * dt * (f1 + f2)
        buf[(k + 1) % L] = x
    return z
