"""The default method: convex-overbounding descent in balanced coordinates (monotone in γ).

Each iteration solves one SDP, :class:`._steps.LinearizedStep`, that moves the Lyapunov–Krasovskii
matrices and the gain together: the bilinear part of Theorem 1 is linearised at the current point
and its remainder bounded by a Schur complement (convex overbounding), so every solution is
feasible for the true condition and the current point is feasible for the step. γ therefore never
rises; a step is also accepted only if a float check of the true LMI passes, so the history is
non-increasing by construction. When the step's point fails that float check only by the solver's
residuals (it sits on the boundary of the LMI: "optimal_inaccurate", largest eigenvalue of Ω ≈ +1e-7)
but promises a clear decrease, its gain is re-certified by a fixed-gain analysis (the LK matrices
re-optimised for that gain by a fixed-gain SDP and, if that point does not verify, by ``analyze``'s
margin SDP at a γ just above the step's; exact verifier); the step is accepted when that γ is lower (logged
``recertified``). Before each step the state coordinates are re-balanced
(x = T x̃ with T = P^{-1/2}, see :func:`jaxdelay.lmi.analysis.transform_system`), which keeps the
SDPs well scaled when the gain grows large (Example 1). The weight τ of the overbound is adapted:
τ balances the size of ΔP against ΔF, and a rejected step shrinks the trust in the linearisation.
"""
from __future__ import annotations

import math
import numpy as np

from ..lmi import solvers
from ..lmi.analysis import back_transform, balancing_transform, transform_system
from ..types import SolveCount, Stop
from ._options import DescentOptions
from ._steps import LinearizedStep, strictly_feasible


def _cond(P):
    w = np.linalg.eigvalsh(0.5 * (P + P.T))
    return math.inf if w[0] <= 0 else w[-1] / w[0]


WINDOW = 5          # accepted iterations over which the relative change of γ is measured
RTOL_WINDOW = 2e-4  # converged when γ fell by less than this (relative) over the window ...
RTOL_STEP = 2e-5    # ... and the last step's relative decrease (the stationarity measure) is below this
TAU_TRIES = (1, -1, 2)  # log10 of the trust weights tried after a rejection, relative to the rejected one
STALL_FROM_N = 9    # plant orders from which :func:`stalled` also stops the descent: there a step SDP costs seconds
STALL_RTOL = 2.5e-3  # ... when the budget left, at the recent rate of decrease, could not lower γ by this (relative)


def stalled(history, remaining, window=WINDOW, rtol=STALL_RTOL) -> bool:
    """The descent cannot gain ``rtol`` (relative) any more: the mean relative decrease per step over the last
    ``window`` accepted steps, times the ``remaining`` steps of the budget, is below ``rtol``. Each step is the
    minimiser of a majorant (see :func:`converged`), whose decreases shrink as it converges, so the recent
    rate bounds what the budget can still bring. Measured at n = 16 (docs/sdp-scale.md): 47 more steps after
    the 13th lowered γ by 0.20 % at ~7 s a step; the test stops that run where a quarter percent is out of
    reach."""
    if len(history) <= window:
        return False
    rate = (history[-1 - window] - history[-1]) / (window * max(history[-1], 1e-300))
    return rate * remaining < rtol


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


def descend(plant, F, vals, h_max, d, opts: DescentOptions = DescentOptions(), info=None):
    """Run the descent from a feasible point. ``vals``: P, Q, R, S, gamma2 (plant coordinates).

    Returns (F, vals, history, log, solves): the last accepted point, the γ of every accepted
    iteration, and the :class:`~jaxdelay.types.SolveCount` of the step SDPs. Stops on :func:`converged`
    (``opts.tol``, if given, replaces ``RTOL_WINDOW``), at ``opts.max_iter``, when γ ≤ ``opts.gamma_target``,
    after four rejected steps in a row, or (plants of order ≥ ``STALL_FROM_N``) on :func:`stalled`. ``info``,
    a dict if given, receives ``stop`` (``converged``, ``budget``, ``target``, ``rejected``, ``stalled``),
    ``window_change`` and ``last_step`` (relative decreases, see :func:`converged`). Progress entries carry
    ``phase = opts.label``.
    """
    run = _Descent(plant, F, vals, h_max, d, opts)
    info = {} if info is None else info
    info.update(stop=Stop.BUDGET, window_change=math.inf, last_step=math.inf)
    for k in range(opts.max_iter):
        if run.reached_target():
            info["stop"] = Stop.TARGET
            break
        stop = run.iterate(k, info)
        if stop:
            info["stop"] = stop
            break
    if run.reached_target():
        info["stop"] = Stop.TARGET
    return run.F, run.cur, run.history, run.log, run.solves


class _Descent:
    """The state of one :func:`descend` run: the current point, its balancing T, the trust balance τ_f
    of ΔP against ΔF, and the record (accepted γ's, log, SDP solves)."""

    def __init__(self, plant, F, vals, h_max, d, opts: DescentOptions):
        self.plant, self.h_max, self.d, self.opts = plant, h_max, d, opts
        self.F = np.asarray(F, float)
        self.cur = dict(vals, F=self.F)
        self.g_prev = math.sqrt(max(self.cur["gamma2"], 0.0))
        self.history, self.log, self.trace = [], [], [self.g_prev]
        self.solves, self.rejects, self.tau_f, self.tau_base = SolveCount(), 0, 1.0, 1.0
        self.T = balancing_transform(self.cur["P"])
        self.rtol_window = RTOL_WINDOW if opts.tol is None else opts.tol

    def reached_target(self) -> bool:
        return self.opts.gamma_target is not None and self.g_prev <= self.opts.gamma_target

    def iterate(self, k, info):
        """One step: solve, check, accept or reject. Returns the stop reason, or None to go on."""
        status, new, ok, tau = self.solve_step()
        if not ok and self.solved(status, new):
            new, ok, status = self.recertify(new, status)
        g_new = math.sqrt(max(new["gamma2"], 0.0)) if ok else math.inf
        accepted = ok and g_new <= self.g_prev * (1 + 1e-9)
        self.log.append({"iteration": self.opts.it0 + k + 1, "gamma": g_new if accepted else self.g_prev, "status": status,
                         "accepted": accepted, "tau": tau, "gain_norm": float(np.linalg.norm(new["F"])) if ok else None})
        if accepted:
            if self.accept(new, g_new, k, info):
                return Stop.CONVERGED
            big = self.plant.n >= STALL_FROM_N
            return Stop.STALLED if big and stalled(self.trace, self.opts.max_iter - k - 1) else None
        return Stop.REJECTED if self.reject() else None

    def balanced(self):
        """(plant, P̃, S̃) in the balanced coordinates x = T x̃; T is renewed when P̃ is ill-conditioned."""
        Pt = self.T.T @ self.cur["P"] @ self.T
        if _cond(Pt) > 30.0:
            self.T = balancing_transform(self.cur["P"])
            Pt = self.T.T @ self.cur["P"] @ self.T
        St = self.T.T @ self.cur["S"] @ self.T
        return transform_system(self.plant, self.T), Pt, St

    def solve_step(self):
        """The linearised step SDP at the current point. Returns (status, new point in plant
        coordinates, whether it solved and passed the float check of the true LMI, τ)."""
        o = self.opts
        pl, Pt, St = self.balanced()
        step = LinearizedStep(pl, self.d is not None, o.bound_kind, structure=o.structure)
        tau = self.tau_f * max(np.linalg.norm(self.F), 1.0) / max(np.linalg.norm(Pt), 1e-12)
        step.set(pl, self.F, Pt, St, self.h_max, self.d, tau, gamma2_cap=self.cur["gamma2"] * (1 + 1e-9) + 1e-300,
                 alpha=None if o.gain_bound is None else float(o.gain_bound), decay=o.decay)
        status, attempts = step.solve(o.chain)
        self.solves.add(attempts)
        new = step.values()
        ok = new["F"] is not None and new["gamma2"] is not None and status not in solvers.INFEASIBLE
        if ok:
            new = back_transform(new, self.T)
            ok = strictly_feasible(pl, dict(step.values()), self.h_max, self.d, decay=o.decay)
        return status, new, ok, tau

    @staticmethod
    def solved(status, new) -> bool:
        """The step SDP returned a point (it failed only the float check of the true LMI)."""
        return new.get("F") is not None and new.get("gamma2") is not None and status not in solvers.INFEASIBLE

    def recertify(self, new, status):
        """The step's gain with its LK matrices re-optimised by a fixed-gain analysis (started in the
        current balanced coordinates), when the step promised a decrease of more than ``RTOL_STEP``
        (the fallback, ``analyze``'s margin SDP at γ = (1 + 10 RTOL_STEP) × the step's γ, when that γ is
        still a decrease). Returns (point, passes the float check, status); the analysis's point is verified exactly and
        float-checked like a step's."""
        from ..certificate import condition_name, sof_controller
        from ..lmi.analysis import analyze, solve_fixed_gain

        g_step = math.sqrt(max(new["gamma2"], 0.0))
        if self.opts.decay is not None or not g_step < self.g_prev * (1 - RTOL_STEP):
            return new, False, status
        F = np.asarray(new["F"], float)
        out = solve_fixed_gain(self.plant, self.plant, F, sof_controller(F), self.h_max, self.d, None,
                               condition_name(False, self.d is not None), T=self.T, rounds=2, chain=solvers.DESIGN_CHAIN)
        self.solves += out.count
        cert = out.cert
        g_try = g_step * (1 + 10 * RTOL_STEP)
        if cert is None and g_try < self.g_prev * (1 - RTOL_STEP):
            # near the LMI's boundary: ``analyze`` at a γ just above the step's (a margin SDP)
            r = analyze(self.plant, F, self.h_max, self.d, gamma=g_try, refine=False, chain=list(solvers.DESIGN_CHAIN))
            # each SDP of the design chain starts with one Clarabel or CVXOPT attempt (SCS only follows one)
            self.solves.add(r.attempts, sdp=solvers.sdp_starts(r.attempts))
            cert = r.certificate
        if cert is None or not cert.gamma < self.g_prev:
            return new, False, status
        vals = dict(cert.point.values(), F=F, gamma2=cert.gamma ** 2)
        ok = strictly_feasible(self.plant, vals, self.h_max, self.d)
        return vals, ok, "recertified"

    def accept(self, new, g_new, k, info) -> bool:
        """Move to the accepted point ``new``; True when :func:`converged`."""
        self.F, self.cur, self.rejects = new["F"], new, 0
        self.history.append(g_new)
        self.g_prev = g_new
        self.trace.append(g_new)
        done, info["window_change"], info["last_step"] = converged(self.trace, rtol_window=self.rtol_window)
        if not done and self.opts.stall is not None and len(self.trace) > WINDOW \
                and info["window_change"] <= self.opts.stall:
            done, info["stalled"] = True, self.opts.stall
        if self.opts.progress:
            self.opts.progress({"iteration": self.opts.it0 + k + 1, "gamma": g_new, "lambda": None, "phase": self.opts.label})
        return done

    def reject(self) -> bool:
        """Try another balance of ΔP against ΔF (×10, ×0.1, ×100 the one rejected first: four distinct
        weights) and re-balance; True after four rejections in a row."""
        self.rejects += 1
        if self.rejects == 1:
            self.tau_base = self.tau_f
        self.tau_f = self.tau_base * 10.0 ** TAU_TRIES[(self.rejects - 1) % len(TAU_TRIES)]
        self.T = balancing_transform(self.cur["P"])
        return self.rejects >= 4
