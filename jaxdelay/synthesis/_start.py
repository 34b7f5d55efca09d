"""Starting gains from a batched JAX search (screening of :mod:`jaxdelay.batched`).

Thousands of random gains are scored at once by necessary conditions of any certificate: every
frozen loop at constant delays in [0, h_max] must be stable, and its largest H∞ norm is a lower
bound on any γ that could be certified. The few best go to the LMI iterations. Gains are drawn
with log-uniform magnitudes, so high-gain designs (Example 1) are sampled as well as small ones.
"""
from __future__ import annotations

import numpy as np

from .._system import System, closed_loop_batch
from ..batched import BATCH, HINF_BATCH, batch_sizes, score, stability_gap


def random_gains(m, p, k, rng, scale_lo=-2.0, scale_hi=4.5):
    mag = 10.0 ** rng.uniform(scale_lo, scale_hi, size=(k, 1, 1))
    return rng.standard_normal((k, m, p)) * mag


def _pad(F, k):
    return np.concatenate([F, np.zeros((-len(F) % k,) + F.shape[1:])]) if len(F) % k else F


def search_start(plant: System, h_max: float, *, keep: int = 4, seed: int = 0, around=None, refine: int = 1,
                 structure=None):
    """The ``keep`` best gains by the screening lower bound, best first: list of (bound, F).

    1024 random gains (log-uniform magnitudes from 10⁻² to 10^4.5, plus perturbations of ``around``)
    are screened for stability of every vertex loop at every constant delay in [0, h_max] (delay
    margins); 64 of the stable ones are scored by their largest constant-delay H∞ norm (a lower bound
    on any γ they could certify); ``refine`` rounds resample around the best (a crude batched
    cross-entropy step). With a bound ``structure``, every gain drawn is projected onto it (fixed entries at
    their values), so every gain returned is of that structure. Above order 8 the batches shrink
    (:func:`jaxdelay.batched.batch_sizes`: 16 and 8 gains at n = 16) and only gains whose loops are stable at
    h = 0 get delay margins.
    """
    rng = np.random.default_rng(seed)
    into = (lambda G: G) if structure is None else (lambda G: np.where(structure.mask, G, structure.F0))
    k, kh = batch_sizes(plant.n)
    F = into(_draw(plant.m, plant.p, rng, around))
    if k < BATCH:
        # a large plant: only k gains get delay margins, the first k of the draw whose loops are stable at
        # h = 0 (A + A_h + B_u F C_y Hurwitz at every vertex: necessary, and n × n eigenvalues only)
        at_zero = np.flatnonzero(_stable_at_zero(plant, F))[:k]
        if len(at_zero) == 0:
            return []   # no drawn gain stabilises even the delay-free loops (_pad would pass the empty batch on)
        F = _pad(F[at_zero], k)
    stable = np.flatnonzero(stability_gap(plant, F, h_max) < 0)
    if len(stable) == 0:
        return []
    pick = stable if len(stable) <= kh else rng.choice(stable, kh, replace=False)
    if around is not None and 0 in stable and 0 not in pick:
        pick[0] = 0
    Fs = F[pick]
    g = score(plant, _pad(Fs, kh), h_max)[: len(Fs)]
    # no resampling round for a large plant: its H∞ scores cost seconds a gain (n = 16: 79 s for the round's 8
    # gains in one measured design, load ~10)
    Fs, g = _resample(plant, h_max, Fs, g, rng, refine if k == BATCH else 0, into, kh)
    return _best_spread(Fs, g, keep)


def _stable_at_zero(plant: System, F):
    """Per gain: every vertex loop at delay zero, A_c + A_h,c of :func:`jaxdelay.closed_loop_batch`, is Hurwitz
    (False for a gain with a non-finite entry)."""
    finite = np.all(np.isfinite(F.reshape(len(F), -1)), axis=1)
    cl = closed_loop_batch(plant, np.where(finite[:, None, None], F, 0.0))
    return finite & np.all(np.linalg.eigvals(np.asarray(cl.A) + np.asarray(cl.Ah)).real.max(axis=-1) < 0, axis=-1)


def _draw(m, p, rng, around):
    """``BATCH`` random gains; with ``around``, a quarter of them perturb it (and the first is it)."""
    F = random_gains(m, p, BATCH, rng)
    if around is not None:
        a = np.asarray(around, float)
        F[: BATCH // 4] = a[None] * (1 + 0.3 * rng.standard_normal((BATCH // 4, m, p)))
        F[0] = a
    return F


def _resample(plant: System, h_max, Fs, g, rng, rounds: int, into=lambda G: G, batch: int = HINF_BATCH):
    """``rounds`` times: ``batch`` perturbations of the 8 best gains, scored and appended."""
    m, p = plant.m, plant.p
    for r in range(rounds):
        order = np.argsort(g)[:8]
        elite = Fs[order][np.isfinite(g[order])]
        if len(elite) == 0:
            break
        spread = 0.3 / (r + 1)
        new = elite[rng.integers(0, len(elite), batch)] * (1 + spread * rng.standard_normal((batch, m, p)))
        new = into(new)
        gn = score(plant, new, h_max)
        Fs, g = np.concatenate([Fs, new]), np.concatenate([g, gn])
    return Fs, g


def _best_spread(Fs, g, keep: int):
    """The best gain of each magnitude band (small, moderate, high gain: the problem has several local
    optima and the lowest screening bound often sits at a high gain the LMI cannot certify as closely),
    then the next best distinct ones, up to ``keep``; (bound, F), best first."""
    out = []
    mags = np.log10(np.linalg.norm(Fs.reshape(len(Fs), -1), axis=1) + 1e-300)
    for lo_, hi_ in ((-np.inf, 0.5), (0.5, 2.0), (2.0, np.inf)):
        band = np.flatnonzero((mags >= lo_) & (mags < hi_) & np.isfinite(g))
        if len(band):
            i = band[np.argmin(g[band])]
            out.append((float(g[i]), Fs[i]))
    out.sort(key=lambda x: x[0])
    for i in np.argsort(g):
        if not np.isfinite(g[i]) or len(out) >= keep:
            break
        if all(np.linalg.norm(Fs[i] - f) > 1e-3 * (1 + np.linalg.norm(f)) for _, f in out):
            out.append((float(g[i]), Fs[i]))
    return out

