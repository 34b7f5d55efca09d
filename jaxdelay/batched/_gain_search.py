"""The two batched screens of the synthesis's start search (:func:`jaxdelay.synthesis._start.search_start`),
here so that a process can load their programs without importing the synthesis (and cvxpy).

Both are necessary conditions of any certificate on a batch of gains: every frozen loop stable at
every constant delay in [0, h_max] (the delay margins), and its largest constant-delay H∞ norm (a
lower bound on any γ it could certify). Fixed batch sizes give one compiled shape per plant.
"""
from __future__ import annotations

import numpy as np
from ._screen import screen

BATCH = 1024  # gains per stability screen (one compiled shape for every call)
HINF_BATCH = 64  # gains per H∞ screen
FULL_SCREEN_MAX_N = 8  # above this plant order the batches shrink (:func:`batch_sizes`)


def batch_sizes(n: int) -> tuple[int, int]:
    """(stability batch, H∞ batch) for plant order ``n``: :data:`BATCH` and :data:`HINF_BATCH` up to
    :data:`FULL_SCREEN_MAX_N`, then shrunk by (8/n)⁶ (at least 16 and 8): the delay margin of one gain
    is an n² × n² eigenproblem, ~n⁶, measured 1.2 s a gain at n = 16 on 2 loaded cores (the 1024-gain
    screen had not finished after 7 minutes there), so the screen's work stays that of n = 8."""
    if n <= FULL_SCREEN_MAX_N:
        return BATCH, HINF_BATCH
    shrink = (FULL_SCREEN_MAX_N / n) ** 6
    return max(16, 8 * int(BATCH * shrink / 8)), max(8, 8 * int(HINF_BATCH * shrink / 8))


def stability_gap(plant, F, h_max):
    """h_max − the smallest delay margin over the vertices, per gain: < 0 exactly where every
    vertex loop is stable at every constant delay in [0, h_max] (inf for non-finite gains)."""

    r = screen(plant, F, h_max, n_samples=0, n_edge=0, hinf=False)
    a = h_max - np.array(r.margin, dtype=float).min(axis=-1)
    return np.where(np.isfinite(a) | (a == -np.inf), a, np.inf)


def score(plant, F, h_max):
    """The largest constant-delay H∞ norm of each gain's vertex loops at 4 delays in [0, h_max] (inf
    where a loop is not stable): the start search's ranking."""

    r = screen(plant, F, h_max, n_delays=4, n_samples=0, n_edge=0, hinf=True)
    g = np.array(r.gamma_lower, dtype=float)
    g[~np.array(r.stable, dtype=bool)] = np.inf
    g[~np.isfinite(g)] = np.inf
    return g


def warm(plant, h_max: float) -> None:
    """Load (or compile) both screens' programs for ``plant``, on zero gains (the shapes are what
    matters): most of it is loading executables from the compilation cache, which holds no Python
    lock, so a process about to design can do it beside other start-up work."""
    k, kh = batch_sizes(plant.n)
    F = np.zeros((k, plant.m, plant.p))
    stability_gap(plant, F, h_max)
    score(plant, F[:kh], h_max)
