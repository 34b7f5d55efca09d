"""Starting gains from a batched JAX search (screening of :mod:`jaxdelay.batched`).

Thousands of random gains are scored at once by necessary conditions of any certificate: every
frozen loop at constant delays in [0, h_max] must be stable, and its largest H∞ norm is a lower
bound on any γ that could be certified. The few best go to the LMI iterations. Gains are drawn
with log-uniform magnitudes, so high-gain designs (Example 1) are sampled as well as small ones.
"""
from __future__ import annotations

import numpy as np

from .._system import System

BATCH = 1024  # one compiled shape for every call


def _score(plant: System, F, h_max):
    from ..batched import screen

    r = screen(plant, F, h_max, n_delays=5, n_samples=0, n_edge=0, hinf=True)
    g = np.array(r.gamma_lower, dtype=float)
    g[~np.asarray(r.stable, bool)] = np.inf
    g[~np.isfinite(g)] = np.inf
    return g


def random_gains(m, p, k, rng, scale_lo=-2.0, scale_hi=4.0):
    mag = 10.0 ** rng.uniform(scale_lo, scale_hi, size=(k, 1, 1))
    return rng.standard_normal((k, m, p)) * mag


def search_start(plant: System, h_max: float, *, n: int = 2 * BATCH, keep: int = 4, seed: int = 0, around=None,
                 refine: int = 2):
    """The ``keep`` best gains by the screening lower bound, best first: list of (bound, F).

    ``around`` (a gain) adds perturbations of it to the pool. ``refine`` rounds resample around the
    best so far with shrinking spread (a crude batched cross-entropy search).
    """
    rng = np.random.default_rng(seed)
    m, p = plant.m, plant.p
    pool = [random_gains(m, p, n, rng)]
    if around is not None:
        a = np.asarray(around, float)
        pool.append(a[None] * (1 + 0.3 * rng.standard_normal((BATCH, m, p))))
    F = np.concatenate(pool)
    F = np.concatenate([F, np.zeros((-len(F) % BATCH, m, p))])
    g = np.concatenate([_score(plant, F[i:i + BATCH], h_max) for i in range(0, len(F), BATCH)])
    for r in range(refine):
        order = np.argsort(g)[:16]
        elite = F[order][np.isfinite(g[order])]
        if len(elite) == 0:
            break
        spread = 0.3 / (r + 1)
        idx = rng.integers(0, len(elite), BATCH)
        new = elite[idx] * (1 + spread * rng.standard_normal((BATCH, m, p))) + spread * 0.1 * rng.standard_normal((BATCH, m, p))
        gn = _score(plant, new, h_max)
        F, g = np.concatenate([F, new]), np.concatenate([g, gn])
    order = np.argsort(g)
    out = []
    for i in order:
        if not np.isfinite(g[i]) or len(out) >= keep:
            break
        # keep distinct candidates only
        if all(np.linalg.norm(F[i] - f) > 1e-3 * (1 + np.linalg.norm(f)) for _, f in out):
            out.append((float(g[i]), F[i]))
    return out


def lower_bound(plant: System, F, h_max: float) -> float:
    """Largest constant-delay H∞ norm of the frozen loops (vertices, edges, samples; delays in [0, h_max]):
    a lower bound on any γ certifiable for this gain (inf when some frozen loop is unstable)."""
    from ..batched import screen

    r = screen(plant, np.asarray(F, float)[None], h_max, n_delays=21, n_samples=16, n_edge=3, hinf=True)
    return float(np.asarray(r.gamma_lower)[0]) if bool(np.asarray(r.stable)[0]) else float("inf")
