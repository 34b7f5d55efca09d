"""Algorithm 1 of Parlakci (2023), faithfully (Section 5; reading notes in NOTES.md).

Step 1: k = 1, F₀ = 0, λ₀ = 10⁴. Step 2: with F = F_{k−1}, λ = λ_{k−1} fixed, find P, Q, R, S with
Σ < 0 (Ω with −λP added to its (1,1) block). Step 3: with P_k, S_k fixed, minimise λ over (Q, R, F, λ)
subject to Ψ < 0 (the same matrix) and the gain bound [[−αI, F'], [F, −I]] < 0 (F'F < αI) or, as
eq. (28) writes it, trace(F'F) < α. Stop when λ_k ≤ −λ* (then Ω < 0: F is certified at this γ);
fail after k_max rounds. γ is fixed inside the algorithm; with no γ given, :func:`design_paper`
searches γ by bisection over runs, as the paper did by hand. Both steps call
:func:`jaxdelay.lmi.conditions.omega` with ``shift`` = λ.
"""
from __future__ import annotations

import math
import time

import cvxpy as cp
import numpy as np

from .._system import augment, is_collapsed_to_sof
from ..certificate import condition_name, dof_controller, sof_controller
from ..lmi import _solvers
from ..lmi.analysis import EPS, certify_values, positive_definite, solve_fixed_gain, sym_var, vertex_lmis
from ._result import DesignResult
from ..types import SolveCount
from ._steps import get_step

LAMBDA0 = 1e4
DEFAULT_ALPHA = 1e10  # |F| < 10⁵: loose enough for Example 1's |F| ~ 2·10⁴
K_MAX = 3000


class Step2:
    """Σ(F, λ) < 0 in P, Q, R, S (feasibility; F and λ are parameters)."""

    def __init__(self, plant, rate_bound, eps=EPS):
        n, m, p = plant.n, plant.m, plant.p
        self.F = cp.Parameter((m, p), name="F")
        self.lam = cp.Parameter(name="lambda")
        self.h_inv2 = cp.Parameter(nonneg=True, name="h_inv2")
        self.one_minus_d = cp.Parameter(name="one_minus_d")
        self.gamma2 = cp.Parameter(nonneg=True, name="gamma2")
        self.P, self.R, self.S = sym_var(n, "P"), sym_var(n, "R"), sym_var(n, "S")
        self.Q = sym_var(n, "Q") if rate_bound else None
        cons = positive_definite(eps, self.P, self.R, self.S, self.Q)
        cons += vertex_lmis(plant, self.F, self.P, self.Q, self.R, self.S, self.h_inv2, self.gamma2, self.one_minus_d, eps,
                            shift=self.lam)
        self.problem = cp.Problem(cp.Minimize(0), cons)


class Step3:
    """min λ over (Q, R, F, λ) with P, S fixed, subject to Ψ < 0 and the gain bound."""

    def __init__(self, plant, rate_bound, kind, eps=EPS):
        n, m, p = plant.n, plant.m, plant.p
        self.P = cp.Parameter((n, n), symmetric=True, name="P")
        self.S = cp.Parameter((n, n), symmetric=True, name="S")
        self.h_inv2 = cp.Parameter(nonneg=True, name="h_inv2")
        self.one_minus_d = cp.Parameter(name="one_minus_d")
        self.gamma2 = cp.Parameter(nonneg=True, name="gamma2")
        self.alpha = cp.Parameter(nonneg=True, name="alpha")
        self.F = cp.Variable((m, p), name="F")
        self.lam = cp.Variable(name="lambda")
        self.R = sym_var(n, "R")
        self.Q = sym_var(n, "Q") if rate_bound else None
        cons = positive_definite(eps, self.R, self.Q)  # P and S are fixed here
        cons += vertex_lmis(plant, self.F, self.P, self.Q, self.R, self.S, self.h_inv2, self.gamma2, self.one_minus_d, eps,
                            shift=self.lam)
        if kind == "trace":
            cons.append(cp.sum_squares(self.F) <= self.alpha)
        else:
            cons.append(cp.bmat([[-self.alpha * np.eye(p), self.F.T], [self.F, -np.eye(m)]]) << 0)
        self.problem = cp.Problem(cp.Minimize(self.lam), cons)


def _val(x):
    return None if x is None or x.value is None else np.array(x.value, float)


def algorithm1(system, plant, dof, h_max, d, gamma, *, k_max=K_MAX, lambda_star=0.0, alpha=DEFAULT_ALPHA,
               gain_bound_kind="spectral", decay=None, progress=None, chain=("CLARABEL",), count=None):
    """One run of Algorithm 1 at fixed γ. Returns (certificate or None, log, k, reason).

    Every SDP solved (Steps 2 and 3, a re-certifying fixed-gain SDP) is added to ``count`` (a
    :class:`~jaxdelay.types.SolveCount`) when one is given.

    ``decay`` σ makes the stopping rule λ_k ≤ −σ (the decay-rate form of eq. 29); otherwise λ*.
    """
    rate = d is not None
    count = SolveCount() if count is None else count
    cond = condition_name(dof, rate)
    s2 = get_step(Step2, plant, rate)
    s3 = get_step(Step3, plant, rate, gain_bound_kind)
    target = -max(lambda_star, decay or 0.0)
    F = np.zeros((plant.m, plant.p))
    lam = LAMBDA0
    log = []
    for p_ in (s2, s3):
        p_.h_inv2.value = 1.0 / (h_max * h_max)
        p_.one_minus_d.value = 1.0 - (d or 0.0)
        p_.gamma2.value = gamma * gamma
    s3.alpha.value = alpha
    for k in range(1, k_max + 1):
        s2.F.value, s2.lam.value = F, lam
        st2, att = _solvers.solve(s2.problem, chain)  # solver warnings are silenced there
        count.add(att)
        P, S = _val(s2.P), _val(s2.S)
        if P is None or st2 in _solvers.INFEASIBLE:
            log.append({"k": k, "lambda": lam, "step2": st2, "step3": None})
            return None, log, k, f"Step 2 infeasible at k = {k} ({st2})"
        s3.P.value, s3.S.value = 0.5 * (P + P.T), 0.5 * (S + S.T)
        st3, att = _solvers.solve(s3.problem, chain)
        count.add(att)
        Fn, lamn = _val(s3.F), None if s3.lam.value is None else float(s3.lam.value)
        entry = {"k": k, "lambda": lamn, "step2": st2, "step3": st3,
                 "gain_norm": None if Fn is None else float(np.linalg.norm(Fn, 2))}
        log.append(entry)
        if progress:
            progress({"iteration": k, "gamma": gamma, "lambda": lamn, "phase": "algorithm 1"})
        if Fn is None or lamn is None:
            return None, log, k, f"Step 3 failed at k = {k} ({st3})"
        F, lam = Fn, lamn
        if lam <= target:
            vals = {"P": s3.P.value, "Q": _val(s3.Q), "R": _val(s3.R), "S": s3.S.value, "gamma2": gamma * gamma}
            ctrl = dof_controller(F, system.m, system.p) if dof else sof_controller(F)
            cert, report, reasons = certify_values(system, ctrl, vals, h_max, d, gamma, cond,
                                                   {"method": "paper", "iterations": k, "lambda": lam})
            if cert is not None:
                return cert, log, k, ""
            # the solver's point is not exact enough: re-certify the gain F_k by a fixed-gain SDP
            fixed = solve_fixed_gain(system, plant, F, ctrl, h_max, d, gamma, cond, chain=chain)
            count += fixed.count
            cert = fixed.cert
            if cert is not None:
                cert.extra.update({"method": "paper", "iterations": k, "lambda": lam})
                entry["note"] = "Step 3's point did not verify (" + "; ".join(reasons) + "); F_k certified by a fixed-gain SDP"
                return cert, log, k, ""
            entry["note"] = "λ_k ≤ −λ* but the certificate did not verify: " + "; ".join(reasons) + "; iterating on"
    return None, log, k_max, f"λ_k > −λ* after k_max = {k_max} iterations (last λ = {lam:.4g})"


def design_paper(system, h_max, d, *, controller="sof", nc=None, gamma=None, max_iter=None, gain_bound=None,
                 gain_bound_kind="spectral", decay=None, progress=None, lambda_star=0.0, bisections=6):
    """Algorithm 1 as a design: at ``gamma``, or (gamma None) the smallest γ found by bisection over runs."""
    t0 = time.perf_counter()
    dof = controller == "dof"
    plant = augment(system, int(nc)) if dof else system
    k_max = K_MAX if max_iter is None else int(max_iter)
    alpha = DEFAULT_ALPHA if gain_bound is None else float(gain_bound)
    runs, total_k, best, count = [], 0, None, SolveCount()
    notes = [f"gain bound: {'F′F < αI' if gain_bound_kind == 'spectral' else 'trace(F′F) < α'} with α = {alpha:g}"]

    def run(g):
        nonlocal total_k, best
        cert, log, k, reason = algorithm1(system, plant, dof, h_max, d, g, k_max=k_max, lambda_star=lambda_star, alpha=alpha,
                                          gain_bound_kind=gain_bound_kind, decay=decay, progress=progress, count=count)
        total_k += k
        runs.append({"gamma": g, "certified": cert is not None, "iterations": k, "reason": reason, "log": log})
        if cert is not None and (best is None or cert.gamma < best[0].gamma):
            best = (cert, k, log)
        return cert is not None

    if gamma is not None:
        run(float(gamma))
    else:
        g = 1.0
        hi = None
        for _ in range(8):
            if run(g):
                hi = g
                break
            g *= 4.0
        if hi is not None:
            lo = hi / 4.0 if len(runs) > 1 else 0.0
            if lo == 0.0:
                g = hi / 2
                while g > 1e-3 and run(g):
                    hi, g = g, g / 2
                lo = g
            for _ in range(bisections):
                mid = math.sqrt(lo * hi) if lo > 0 else hi / 2
                if run(mid):
                    hi = mid
                else:
                    lo = mid
    cond = condition_name(dof, d is not None)
    wall = time.perf_counter() - t0
    if best is None:
        last = runs[-1]
        return DesignResult(False, None, h_max, d, None, total_k, [], "not_certified", wall, None, [last["reason"]], "paper",
                            cond, count, last["log"], None, notes, None, {"runs": _summ(runs)})
    cert, k, log = best
    collapsed = is_collapsed_to_sof(cert.gain(), system.m, system.p, rtol=1e-7) if dof else None
    hist = [r["gamma"] for r in runs if r["certified"]]
    hist = [min(hist[: i + 1]) for i in range(len(hist))]
    return DesignResult(True, cert.gamma, h_max, d, cert, total_k, hist, "certified", wall, cert.controller, [], "paper", cond,
                        count, log, collapsed, notes, None, {"runs": _summ(runs), "iterations_last_run": k})


def _summ(runs):
    return [{k: v for k, v in r.items() if k != "log"} for r in runs]
