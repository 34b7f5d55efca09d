"""The default method: convex-overbounding descent in balanced coordinates (monotone in γ).

Each iteration solves one SDP, :class:`._steps.LinearizedStep`, that moves the Lyapunov–Krasovskii
matrices and the gain together: the bilinear part of Theorem 1 is linearised at the current point
and its remainder bounded by a Schur complement (convex overbounding), so every solution is
feasible for the true condition and the current point is feasible for the step. γ therefore never
rises; a step is also accepted only if a float check of the true LMI passes, so the history is
non-increasing by construction. Before each step the state coordinates are re-balanced
(x = T x̃ with T = P^{-1/2}, see :func:`jaxdelay.lmi.analysis.transform_system`), which keeps the
SDPs well scaled when the gain grows large (Example 1). The weight τ of the overbound is adapted:
τ balances the size of ΔP against ΔF, and a rejected step shrinks the trust in the linearisation.
"""
from __future__ import annotations

import math
import time
import warnings

import numpy as np

from ..lmi import _solvers
from ..lmi.analysis import back_transform, balancing_transform, transform_system
from ._steps import LinearizedStep, get_step, strictly_feasible


def _cond(P):
    w = np.linalg.eigvalsh(0.5 * (P + P.T))
    return math.inf if w[0] <= 0 else w[-1] / w[0]


def descend(plant, F, vals, h_max, d, *, max_iter=60, tol=1e-3, gamma_target=None, gain_bound=None,
            gain_bound_kind="spectral", decay=None, progress=None, chain=("CLARABEL",), it0=0):
    """Run the descent from a feasible point. ``vals``: P, Q, R, S, gamma2 (plant coordinates).

    Returns (F, vals, history, log, solves): the last accepted point and the γ of every accepted
    iteration. Stops at ``max_iter``, when γ improves by less than ``tol`` (relative) over three
    iterations, when γ ≤ ``gamma_target``, or after repeated rejected steps.
    """
    rate = d is not None
    F = np.asarray(F, float)
    cur = dict(vals, F=F)
    g_prev = math.sqrt(max(cur["gamma2"], 0.0))
    history, log = [], []
    solves, rejects = 0, 0
    tau_f = 1.0
    T = balancing_transform(cur["P"])
    kind = gain_bound_kind if gain_bound is not None else None
    for k in range(max_iter):
        if gamma_target is not None and g_prev <= gamma_target:
            break
        Pt = T.T @ cur["P"] @ T
        if _cond(Pt) > 30.0:
            T = balancing_transform(cur["P"])
            Pt = T.T @ cur["P"] @ T
        St = T.T @ cur["S"] @ T
        pl = transform_system(plant, T)
        step = get_step(LinearizedStep, pl, rate, kind, decay)
        tau = tau_f * max(np.linalg.norm(F), 1.0) / max(np.linalg.norm(Pt), 1e-12)
        step.set(F, Pt, St, h_max, d, tau, gamma2_cap=cur["gamma2"] * (1 + 1e-9) + 1e-300,
                 alpha=None if gain_bound is None else float(gain_bound))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            status, attempts = _solvers.solve(step.problem, chain)
        solves += 1
        new = step.values()
        ok = new["F"] is not None and new["gamma2"] is not None and status not in _solvers.INFEASIBLE
        if ok:
            new = back_transform(new, T)
            ok = strictly_feasible(pl, dict(step.values()), h_max, d, decay=decay)
        g_new = math.sqrt(max(new["gamma2"], 0.0)) if ok else math.inf
        accepted = ok and g_new <= g_prev * (1 + 1e-9)
        entry = {"iteration": it0 + k + 1, "gamma": g_new if accepted else g_prev, "status": status, "accepted": accepted,
                 "tau": tau, "gain_norm": float(np.linalg.norm(new["F"])) if ok else None}
        log.append(entry)
        if accepted:
            F, cur, rejects = new["F"], new, 0
            history.append(g_new)
            g_prev = g_new
            if progress:
                progress({"iteration": it0 + k + 1, "gamma": g_new, "lambda": None, "phase": "descent"})
            if len(history) >= 4 and history[-4] - history[-1] <= tol * history[-1]:
                break
        else:
            rejects += 1
            tau_f *= 10.0 if rejects % 2 else 0.01  # try the other balance of ΔP against ΔF
            T = balancing_transform(cur["P"])
            if rejects >= 4:
                break
    return F, cur, history, log, solves
