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

import numpy as np

from ..lmi import _solvers
from ..lmi.analysis import back_transform, balancing_transform, transform_system
from ..types import SolveCount
from ._steps import LinearizedStep, get_step, strictly_feasible


def _cond(P):
    w = np.linalg.eigvalsh(0.5 * (P + P.T))
    return math.inf if w[0] <= 0 else w[-1] / w[0]


WINDOW = 5          # accepted iterations over which the relative change of γ is measured
RTOL_WINDOW = 2e-4  # converged when γ fell by less than this (relative) over the window ...
RTOL_STEP = 2e-5    # ... and the last step's relative decrease (the stationarity measure) is below this


def converged(history, window=WINDOW, rtol_window=RTOL_WINDOW, rtol_step=RTOL_STEP):
    """The convergence test of the descent on the accepted γ's (the start point first).

    Two conditions, both needed: the relative change of γ over the last ``window`` accepted steps
    is below ``rtol_window``, and the relative decrease of the last step is below ``rtol_step``.
    The step is the minimiser of a convex majorant of γ around the current point that is exact to
    first order there (convex overbounding), so its decrease vanishes exactly at first-order
    stationary points of the condition in (P, Q, R, S, F): it is the stationarity measure of a
    majorise–minimise method. Returns (converged, window change, last step decrease).
    """
    if len(history) < 2:
        return False, math.inf, math.inf
    last = (history[-2] - history[-1]) / max(history[-1], 1e-300)
    if len(history) <= window:
        return False, (history[0] - history[-1]) / max(history[-1], 1e-300), last
    win = (history[-1 - window] - history[-1]) / max(history[-1], 1e-300)
    return (win <= rtol_window and last <= rtol_step), win, last


def descend(plant, F, vals, h_max, d, *, max_iter=60, tol=None, gamma_target=None, gain_bound=None,
            gain_bound_kind="spectral", decay=None, progress=None, chain=("CLARABEL",), it0=0, label="descent", info=None):
    """Run the descent from a feasible point. ``vals``: P, Q, R, S, gamma2 (plant coordinates).

    Returns (F, vals, history, log, solves): the last accepted point, the γ of every accepted
    iteration, and the :class:`~jaxdelay.types.SolveCount` of the step SDPs. Stops on :func:`converged` (``tol``, if given, replaces ``RTOL_WINDOW``), at
    ``max_iter``, when γ ≤ ``gamma_target``, or after four rejected steps in a row. ``info``, a
    dict if given, receives ``stop`` (``converged``, ``budget``, ``target``, ``rejected``),
    ``window_change`` and ``last_step`` (relative decreases, see :func:`converged`). Progress
    entries carry ``phase = label``.
    """
    rate = d is not None
    F = np.asarray(F, float)
    cur = dict(vals, F=F)
    g_prev = math.sqrt(max(cur["gamma2"], 0.0))
    history, log = [], []
    solves, rejects = SolveCount(), 0
    tau_f = 1.0
    T = balancing_transform(cur["P"])
    kind = gain_bound_kind if gain_bound is not None else None
    info = {} if info is None else info
    info.update(stop="budget", window_change=math.inf, last_step=math.inf)
    rtol_window = RTOL_WINDOW if tol is None else tol
    trace = [g_prev]
    for k in range(max_iter):
        if gamma_target is not None and g_prev <= gamma_target:
            info["stop"] = "target"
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
        status, attempts = _solvers.solve(step.problem, chain)  # solver warnings are silenced there
        solves.add(attempts)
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
            trace.append(g_new)
            done, info["window_change"], info["last_step"] = converged(trace, rtol_window=rtol_window)
            if progress:
                progress({"iteration": it0 + k + 1, "gamma": g_new, "lambda": None, "phase": label})
            if done:
                info["stop"] = "converged"
                break
        else:
            rejects += 1
            tau_f *= 10.0 if rejects % 2 else 0.01  # try the other balance of ΔP against ΔF
            T = balancing_transform(cur["P"])
            if rejects >= 4:
                info["stop"] = "rejected"
                break
    if gamma_target is not None and g_prev <= gamma_target:
        info["stop"] = "target"
    return F, cur, history, log, solves
