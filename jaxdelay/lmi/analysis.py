"""Fixed-gain analysis: the smallest certified γ, feasibility at a γ, the largest certified h_max.

For a fixed gain F (or F̄ of a DOF controller) the conditions of Theorem 1 / Corollary 1 are LMIs
in (P, Q, R, S, γ²), and feasibility is monotone in γ, so "min γ" is one SDP (NOTES.md). The
problem is built once per (plant, condition) with cvxpy ``Parameter`` s for F, h_max⁻² and 1 − d
(DPP), and re-solved for new values without recompiling.
"""
from __future__ import annotations

import dataclasses
import math
import time
from typing import Any

import cvxpy as cp
import numpy as np

from .._system import System, augment, dof_to_Fbar, gain_shape_error
from ..certificate import Certificate, condition_name, dof_controller, sof_controller
from ..errors import InputError
from ..verify import VerificationReport, verify
from . import _solvers
from .conditions import Ops, omega

EPS = 1e-7  # strictness margin: P, Q, R, S ⪰ εI and Ω̂ ⪯ −εI, so solver tolerance cannot flip a sign
CVX_OPS = Ops(cp.bmat, lambda r, c: np.zeros((r, c)), lambda k: np.eye(k), lambda h: h)  # h arrives as h_max⁻²


def sym_var(n, name):
    return cp.Variable((n, n), symmetric=True, name=name)


def lmi_le(M, eps):
    """M ⪯ −εI for a (symbolically) square cvxpy expression, symmetrised explicitly."""
    k = M.shape[0]
    return 0.5 * (M + M.T) << -eps * np.eye(k)


@dataclasses.dataclass
class AnalysisResult:
    """Outcome of one fixed-gain analysis. ``gamma`` is certified only when ``certified``.

    ``gamma_solver`` is the solver's optimum of γ (an estimate, not a proof); ``gamma`` the value
    at which the verifier accepted the certificate (never below ``gamma_solver`` in practice).
    """

    certified: bool
    gamma: float | None
    gamma_solver: float | None
    h_max: float
    d: float | None
    condition: str
    status: str
    solver: str | None
    solve_time: float
    wall_time: float
    attempts: list
    certificate: Certificate | None
    verification: VerificationReport | None
    reasons: list[str]
    notes: list[str] = dataclasses.field(default_factory=list)

    def to_dict(self) -> dict:
        out = {k: getattr(self, k) for k in ("certified", "gamma", "gamma_solver", "h_max", "d", "condition",
                                             "status", "solver", "solve_time", "wall_time", "reasons")}
        out["attempts"] = [dataclasses.asdict(a) for a in self.attempts]
        out["margins"] = self.verification.margins if self.verification else None
        out["marginal"] = self.verification.marginal if self.verification else None
        out["notes"] = list(self.notes) + (self.verification.notes if self.verification else [])
        return out


def resolve_controller(system: System, controller) -> tuple[System, np.ndarray, dict]:
    """(plant for the LMI, static gain, controller dict) from an F array or a DOF dict."""
    if isinstance(controller, dict) and controller.get("kind") == "dof":
        nc = int(controller["nc"])
        plant = augment(system, nc)
        Fbar = dof_to_Fbar(controller["Ac"], controller["Bc"], controller["Cc"], controller["Dc"])
        err = gain_shape_error(Fbar, plant.m, plant.p, "F̄ = [[Dc, Cc], [Bc, Ac]]")
        if err:
            raise InputError(err, field="controller")
        return plant, Fbar, dof_controller(Fbar, system.m, system.p)
    if isinstance(controller, dict):
        controller = controller["F"]
    F = np.asarray(controller, dtype=float)
    err = gain_shape_error(F, system.m, system.p)
    if err:
        raise InputError(err, field="gain")
    return system, F, sof_controller(F)


def check_rate(d, theorem: bool) -> float | None:
    if d is None:
        return None
    d = float(d)
    if not math.isfinite(d) or d < 0:
        raise InputError(f"d must be a finite number >= 0 (a bound on the delay rate), got {d}", field="d")
    return d


class AnalysisProblem:
    """min γ² s.t. the Theorem 1 (``rate_bound``) or Corollary 1 LMIs at every vertex, F fixed.

    Built once; :meth:`solve` sets the parameters and re-solves.
    """

    def __init__(self, plant: System, rate_bound: bool, eps: float = EPS):
        n, m, p = plant.n, plant.m, plant.p
        self.plant, self.rate_bound, self.eps = plant, rate_bound, eps
        self.F = cp.Parameter((m, p), name="F")
        self.h_inv2 = cp.Parameter(nonneg=True, name="h_inv2")
        self.one_minus_d = cp.Parameter(name="one_minus_d")
        self.P, self.R, self.S = sym_var(n, "P"), sym_var(n, "R"), sym_var(n, "S")
        self.Q = sym_var(n, "Q") if rate_bound else None
        self.gamma2 = cp.Variable(nonneg=True, name="gamma2")
        I = np.eye(n)
        cons = [self.P >> eps * I, self.R >> eps * I, self.S >> eps * I]
        if rate_bound:
            cons.append(self.Q >> eps * I)
        d_expr = None if not rate_bound else 1 - self.one_minus_d
        for i in range(plant.n_vertices):
            Om = omega(plant.vertex(i), self.F, self.P, self.Q, self.R, self.S, self.h_inv2, self.gamma2, d_expr, ops=CVX_OPS)
            cons.append(lmi_le(Om, eps))
        self.problem = cp.Problem(cp.Minimize(self.gamma2), cons)
        assert self.problem.is_dcp(dpp=True)

    def solve(self, F, h_max: float, d: float | None = None, chain=None):
        self.F.value = np.asarray(F, dtype=float)
        self.h_inv2.value = 1.0 / (h_max * h_max)
        self.one_minus_d.value = 1.0 - (d or 0.0)
        status, attempts = _solvers.solve(self.problem, chain)
        return status, attempts

    def values(self):
        def val(x):
            return None if x is None or x.value is None else np.array(x.value, dtype=float)
        return {"P": val(self.P), "Q": val(self.Q), "R": val(self.R), "S": val(self.S),
                "gamma2": None if self.gamma2.value is None else float(self.gamma2.value)}


_CACHE: dict[Any, AnalysisProblem] = {}


def get_problem(plant: System, rate_bound: bool, eps: float = EPS) -> AnalysisProblem:
    """One compiled problem per (plant matrices, condition, ε) in this process."""
    key = (tuple(np.asarray(getattr(plant, k)).tobytes() for k in ("A", "Ah", "Bw", "Bu", "Cz", "Du", "Dzw", "Cy", "Dyw")),
           tuple(np.asarray(plant.A).shape), plant.m, plant.p, plant.q, plant.r, rate_bound, eps)
    if key not in _CACHE:
        _CACHE[key] = AnalysisProblem(plant, rate_bound, eps)
    return _CACHE[key]


def certify_values(system: System, controller: dict, vals: dict, h_max: float, d: float | None, gamma_target: float | None,
                   condition: str, extra: dict | None = None, bumps=(0.0, 1e-9, 1e-7, 1e-5, 1e-3)):
    """Turn solver output into a verified certificate, or say why not.

    Tries γ = max(γ_solver, γ_target) and a few slightly larger values (the verifier's exact
    arithmetic sees the solver's residuals); any γ the verifier accepts is a valid bound.
    Returns (certificate or None, report or None, reasons).
    """
    g2 = vals.get("gamma2")
    mats = [vals.get(k) for k in ("P", "R", "S")] + ([vals.get("Q")] if condition in ("theorem1", "theorem2") else [])
    if g2 is None or any(M is None for M in mats):
        return None, None, ["the solver returned no point"]
    if not all(np.all(np.isfinite(M)) for M in mats) or not math.isfinite(g2):
        return None, None, ["the solver returned NaN or Inf"]
    g_solver = math.sqrt(max(g2, 0.0))
    base = g_solver if gamma_target is None else max(g_solver, gamma_target)
    if gamma_target is not None and g_solver > gamma_target * (1 + 1e-6):
        return None, None, [f"minimum γ for this gain is {g_solver:.6g} > {gamma_target:.6g}"]
    report = None
    for b in bumps:
        g = base * (1 + b) if base > 0 else b or 1e-12
        sym = {k: (None if vals.get(k) is None else 0.5 * (vals[k] + vals[k].T)) for k in "PQRS"}
        if condition in ("corollary1", "corollary2"):
            sym["Q"] = None
        cert = Certificate(condition, float(h_max), None if condition in ("corollary1", "corollary2") else float(d or 0.0),
                           float(g), controller, sym["P"], sym["Q"], sym["R"], sym["S"], dict(extra or {}))
        report = verify(system, cert)
        if report.certified:
            return cert, report, []
        if gamma_target is not None and b > 0 and g > gamma_target * (1 + 1e-6):
            # a bump past the requested γ certifies a different claim; stop here
            break
    return None, report, list(report.reasons) if report else ["not verified"]


def analyze(system: System, controller, h_max: float, d: float | None = None, gamma: float | None = None,
            *, chain=None, eps: float = EPS) -> AnalysisResult:
    """Certified γ for a fixed controller at (h_max, d): Theorem 1 when d is given, else Corollary 1.

    Parameters
    ----------
    system : the plant.
    controller : an SOF gain F (m × p), or a DOF dict ``{"kind": "dof", "nc", "Ac", "Bc", "Cc", "Dc"}``
        (then Theorem 2 / Corollary 2 on the augmented plant).
    h_max : delay bound (> 0).
    d : delay-rate bound (Theorem 1/2); None for Corollary 1/2 (any rate).
    gamma : if given, only decide feasibility at this γ (the certificate is written at γ).

    Returns
    -------
    AnalysisResult; ``gamma`` is the smallest certified γ (or the requested γ), or None.
    """
    if not (isinstance(h_max, (int, float)) and math.isfinite(h_max) and h_max > 0):
        raise InputError(f"h_max must be a finite number > 0, got {h_max}", field="h_max")
    if gamma is not None and not (math.isfinite(gamma) and gamma > 0):
        raise InputError(f"gamma must be a finite number > 0, got {gamma}", field="gamma")
    d = check_rate(d, True)
    notes = []
    if d is not None and d >= 1:
        # −(1 − d)Q ⪰ 0 in the (2,2) block: Q only adds to the (1,1) block, so Theorem 1 with d ≥ 1
        # holds only if Corollary 1 does (take Q = 0); use Corollary 1, which covers any delay rate.
        notes.append(f"d = {d:g} >= 1: the Q term of Theorem 1 cannot help, so Corollary 1 (any delay rate) is used")
        d = None
    plant, F, ctrl = resolve_controller(system, controller)
    dof = ctrl["kind"] == "dof"
    rate = d is not None
    cond = condition_name(dof, rate)
    t0 = time.perf_counter()
    prob = get_problem(plant, rate, eps)
    status, attempts = prob.solve(F, h_max, d, chain)
    vals = prob.values()
    solve_time = sum(a.solve_time for a in attempts if math.isfinite(a.solve_time))
    g_solver = None if vals["gamma2"] is None else math.sqrt(max(vals["gamma2"], 0.0))
    solver = attempts[-1].solver if attempts else None
    if status in _solvers.INFEASIBLE:
        cert, report, reasons = None, None, [f"LMI infeasible for this gain ({status}, {solver})"]
    else:
        extra = {"solver": solver, "status": status, "solve_time": solve_time}
        cert, report, reasons = certify_values(system, ctrl, vals, h_max, d, gamma, cond, extra)
        if status in _solvers.INACCURATE and cert is not None:
            report.notes.append(f"solver status was {status}; the certificate verified regardless")
        if cert is None and status not in _solvers.SOLUTION_PRESENT:
            reasons = [f"solver status {status}"] + reasons
    return AnalysisResult(cert is not None, None if cert is None else cert.gamma, g_solver, float(h_max), d, cond, status, solver,
                          solve_time, time.perf_counter() - t0, attempts, cert, report, reasons, notes)


def min_gamma(system, controller, h_max, d=None, **kw) -> AnalysisResult:
    """Smallest certified γ for a fixed controller (one SDP); see :func:`analyze`."""
    return analyze(system, controller, h_max, d, None, **kw)


@dataclasses.dataclass
class MaxHResult:
    """Largest h_max found certified at γ by bisection. LMI feasibility need not be monotone in
    h_max, so certified points above ``h_max`` may exist; everything in ``history`` was checked."""

    h_max: float | None
    gamma: float
    certified: bool
    certificate: Certificate | None
    history: list[tuple[float, bool, float | None]]
    note: str = "LMI feasibility need not be monotone in h_max: the bisection's answer is the largest certified value it met"


def max_h(system, controller, gamma: float, d=None, *, h_start: float = 0.1, h_min: float = 1e-3, h_cap: float = 100.0,
          rtol: float = 1e-3, **kw) -> MaxHResult:
    """Largest certified h_max at γ for a fixed controller: bracket from ``h_start`` (doubling up or
    halving down), then bisection to relative width ``rtol``."""
    hist = []
    best = None

    def ok(h):
        nonlocal best
        r = analyze(system, controller, h, d, gamma, **kw)
        hist.append((h, r.certified, r.gamma_solver))
        if r.certified and (best is None or h > best.h_max):
            best = r.certificate
        return r.certified

    lo = h_start
    while not ok(lo):
        lo /= 2
        if lo < h_min:
            return MaxHResult(None, gamma, False, None, hist)
    hi = lo * 2
    if hi <= h_start * 2 and lo < h_start:
        hi = lo * 2  # the failing value above lo is known
    else:
        while hi <= h_cap and ok(hi):
            lo, hi = hi, hi * 2
        if hi > h_cap:
            return MaxHResult(lo, gamma, True, best, hist, note=f"certified up to the cap h_max = {lo}; larger values not tried")
    while (hi - lo) > rtol * lo:
        mid = 0.5 * (lo + hi)
        if ok(mid):
            lo = mid
        else:
            hi = mid
    return MaxHResult(best.h_max if best else lo, gamma, True, best, hist)
