"""Fixed-gain analysis: the smallest certified γ, feasibility at a γ, the largest certified h_max.

For a fixed gain the conditions are LMIs (:mod:`._builders`); :func:`solve_fixed_gain` solves them,
re-balancing the coordinates when the point does not verify (:mod:`._balancing`), and every
γ it reports passed the exact verifier (:mod:`._certify`). :func:`analyze` adds the rescues: a
solve at a larger h_max for a tiny one, a margin SDP at a requested γ, bisection of the min-γ
boundary (:mod:`._mingamma`).
"""
from __future__ import annotations

import dataclasses
import math
import time
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from .._defaults import ANALYSIS_MAX_H_RTOL
from .._limits import check_entries, check_gamma, check_h_max
from .._search import largest_h
from .._system import System, augment, dof_to_Fbar, gain_shape_error
from ..certificate import Certificate, dof_controller, sof_controller
from ..errors import InputError
from ..types import Controller, SolveCount
from . import _solvers
from ._balancing import back_transform, balancing_of_state, balancing_transform, condition_number, lyapunov_guess, transform_system
from ._builders import EPS, get_problem
from ._certify import certify_values
from ._conic import check_sdp_memory, check_sdp_size
from ._mingamma import GAMMA_RTOL, certify_at, refine_min_gamma
from .conditions import Condition, get_condition
from ..problem import Problem
from ._embed import embed_certificate

if TYPE_CHECKING:
    from ..verification import VerificationReport


@dataclasses.dataclass
class AnalysisResult:
    """Outcome of one fixed-gain analysis. ``gamma`` is certified only when ``certified``.

    Attributes
    ----------
    certified : bool
        The exact verifier accepted ``certificate``.
    gamma : float or None
        The γ at which the verifier accepted the certificate (None when not certified).
    gamma_solver : float or None
        The solver's optimum of γ: an estimate, not a proof (never above ``gamma`` in practice).
    h_max, d, d_min : float or None
        The delay class analysed (d None: any rate; d_min None: one-sided).
    condition : str
        The condition's name.
    status, solver : str
        The last solver's status and name.
    solve_time, wall_time : float
        Seconds in the solver and in all.
    attempts : list
        Every solver attempt (name, status, time).
    certificate : Certificate or None
    verification : VerificationReport or None
        The exact verifier's report.
    reasons : list of str
        Why it is not certified (empty when it is).
    notes : list of str
        What was done beyond the plain SDP (condition changes, refinement, embedding).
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
    d_min: float | None = None  # the lower delay-rate bound of a two-sided condition (None: one-sided)

    def to_dict(self) -> dict:
        """The result as a JSON-ready dict (``jaxdelay analyze --json``), with the verifier's margins and notes.

        Returns
        -------
        dict
        """
        out = {k: getattr(self, k) for k in ("certified", "gamma", "gamma_solver", "h_max", "d", "condition",
                                             "status", "solver", "solve_time", "wall_time", "reasons")}
        if self.d_min is not None:
            out["d_min"] = self.d_min
        out["attempts"] = [dataclasses.asdict(a) for a in self.attempts]
        out["margins"] = self.verification.margins if self.verification else None
        out["marginal"] = self.verification.marginal if self.verification else None
        out["notes"] = list(self.notes) + (self.verification.notes if self.verification else [])
        return out


def resolve_controller(system: System, controller) -> tuple[System, np.ndarray, dict]:
    """(plant for the LMI, static gain, controller dict) from a Controller, an F array or a DOF dict."""
    if isinstance(controller, Controller):
        controller = controller.to_dict()
    if isinstance(controller, dict) and controller.get("kind") == "dof":
        nc = int(controller["nc"])
        plant = augment(system, nc)
        Fbar = dof_to_Fbar(controller["Ac"], controller["Bc"], controller["Cc"], controller["Dc"])
        err = gain_shape_error(Fbar, plant.m, plant.p, "F̄ = [[Dc, Cc], [Bc, Ac]]")
        if err:
            raise InputError(err, field="controller")
        check_entries(Fbar, field="controller", what="F̄ = [[Dc, Cc], [Bc, Ac]]")
        return plant, Fbar, dof_controller(Fbar, system.m, system.p)
    if isinstance(controller, dict):
        controller = controller["F"]
    F = np.asarray(controller, dtype=float)
    err = gain_shape_error(F, system.m, system.p)
    if err:
        raise InputError(err, field="gain")
    check_entries(F, field="gain", what="the gain F")
    return system, F, sof_controller(F)


def check_rate(d, theorem: bool) -> float | None:
    if d is None:
        return None
    d = float(d)
    if not math.isfinite(d) or d < 0:
        raise InputError(f"d must be a finite number >= 0 (a bound on the delay rate), got {d}", field="d")
    return d


def resolve_condition(condition, dof: bool, d: float | None, d_min: float | None = None, *, d_min_field: str = "d_min"):
    """(Condition, d, notes) actually used: ``condition`` (a Condition, a name, or None for the paper's
    default for the controller and d) with the d ≥ 1 rule of :meth:`Condition.resolve_rate` applied;
    ``d_min`` (given) asks for its two-sided form d_min ≤ ḣ ≤ d (:meth:`Condition.with_d_min`: an
    InputError naming ``d_min_field`` when the condition has none, d is missing or d_min > d)."""
    if isinstance(condition, Condition):
        base = condition.for_controller(dof).with_d_min(d_min, d=d, field=d_min_field)
    else:
        # d ≥ 1 falls back to the any-rate form; name it with the rate it was asked with
        base = get_condition(condition, dof=dof, d=d, d_min=d_min, d_min_field=d_min_field)
    return base.resolve_rate(d)


class FixedGainSolve(NamedTuple):
    """What :func:`solve_fixed_gain` returns (its first nine fields unpack as the 9-tuple it used to be): the best
    verified certificate or None, its report, the reasons when none, the last solver status and
    name, every solver attempt, the solver's smallest γ (an estimate), solve time and notes; ``count``
    the SDPs solved (one per balancing round) and their solver calls."""

    cert: Certificate | None
    report: "VerificationReport | None"
    reasons: list
    status: str
    solver: str | None
    attempts: list
    gamma_solver: float | None
    solve_time: float
    notes: list
    count: SolveCount


@dataclasses.dataclass(frozen=True)
class _Case:
    """One fixed-gain question: the plant of the LMI, its gain and controller, (h_max, d), condition."""

    system: System
    plant: System
    F: np.ndarray
    ctrl: dict
    h_max: float
    d: float | None
    cond: Condition
    chain: object
    eps: float

    def solve(self, gamma, h_max=None) -> FixedGainSolve:
        return solve_fixed_gain(self.system, self.plant, self.F, self.ctrl, self.h_max if h_max is None else h_max,
                                self.d, gamma, self.cond, chain=self.chain, eps=self.eps)


def analyze(system: System, controller, h_max: float | None = None, d: float | None = None, gamma: float | None = None,
            *, condition=None, chain=None, eps: float = EPS, refine: bool = True, start: Certificate | None = None,
            d_min: float | None = None) -> AnalysisResult:
    """Certified γ for a fixed controller at (h_max, d): Theorem 1 when d is given, else Corollary 1.

    Parameters
    ----------
    system : the plant, or a :class:`~jaxdelay.Problem` (``analyze(problem, controller)``: h_max, d,
        d_min, γ and the condition are the problem's).
    controller : a :class:`jaxdelay.Controller`, an SOF gain F (m × p), or a DOF dict ``{"kind": "dof", "nc", "Ac", "Bc", "Cc", "Dc"}``
        (then Theorem 2 / Corollary 2 on the augmented plant).
    h_max : delay bound (> 0).
    d : delay-rate bound (Theorem 1/2); None for Corollary 1/2 (any rate).
    d_min : lower delay-rate bound (ḣ ≥ d_min, needs ``d`` and a condition with a two-sided form:
        ``wirtinger``, ``bessel-legendre-N`` or ``free-matrix``); None: ḣ unbounded below (the paper's setting).
    gamma : if given, only decide feasibility at this γ (the certificate is written at γ).
    condition : a :class:`~jaxdelay.lmi.conditions.Condition` or its name (``"wirtinger"``, …);
        None: the paper's (Theorem 1/2 with d, Corollary 1/2 without).
    start : a certificate of this gain under a condition ``condition`` contains (e.g. Theorem 1 under
        ``wirtinger``), at this h_max: embedded (:func:`jaxdelay.lmi._embed.embed_certificate`, no
        solver) and the SDP re-solved in the coordinates its P balances; used when that certifies a
        smaller γ than the SDP alone (so the answer is never above ``start``'s γ).
    refine : without ``gamma``: when the solver's optimum verifies only well above itself (or not
        at all), bisect γ with margin SDPs until the certified γ is within
        :data:`~jaxdelay.lmi._mingamma.GAMMA_RTOL` (relative) of the lower end
        (:func:`jaxdelay.lmi._mingamma.refine_min_gamma`).

    Returns
    -------
    AnalysisResult; ``gamma`` is the smallest certified γ (or the requested γ), or None.

    Raises
    ------
    InputError
        A Problem given with any of ``h_max``, ``d``, ``gamma``, ``condition``, ``d_min`` (field ``h_max``);
        an h_max, γ or d out of range, a controller that does not fit the plant, an unknown condition, or
        an SDP too large for this machine's memory or the solver memory budget (``JAXDELAY_SDP_MEMORY_GB``;
        the message names the field).
    """

    if isinstance(system, Problem):  # analyze(problem, controller): the problem's delays, condition and γ
        if h_max is not None or d is not None or gamma is not None or condition is not None or d_min is not None:
            raise InputError("analyze(problem, controller) takes the delays, condition and γ from the problem",
                             field="h_max")
        pr = system
        system, h_max, d, gamma, condition, d_min = pr.system, pr.h_max, pr.d, pr.gamma, pr.condition, pr.d_min
    h_max = check_h_max(h_max)
    gamma = None if gamma is None else check_gamma(gamma)
    d = check_rate(d, True)
    plant, F, ctrl = resolve_controller(system, controller)
    cond, d, notes = resolve_condition(condition, ctrl["kind"] == "dof", d, d_min)
    check_sdp_size(plant, cond, h_max, d)
    check_sdp_memory(plant, cond, h_max, d, "analysis", chain=chain, structured=True)
    case = _Case(system, plant, F, ctrl, h_max, d, cond, chain, eps)
    t0 = time.perf_counter()
    out = case.solve(gamma)
    out = out._replace(notes=notes + out.notes)
    if out.cert is None and (out.status not in _solvers.INFEASIBLE or h_max < 1e-2):
        out = _from_larger_h(case, gamma, out)
    if gamma is not None and out.cert is None and out.status not in _solvers.INFEASIBLE:
        out = _at_gamma(case, gamma, out)
    if gamma is None and refine:
        out = _refine(case, out)
    if start is not None:
        out = _from_start(case, gamma, start, out)
    if cond.two_sided and (gamma is None or out.cert is None):
        out = _from_one_sided(case, gamma, refine, out)
    return AnalysisResult(out.cert is not None, None if out.cert is None else out.cert.gamma, out.gamma_solver,
                          float(h_max), d, cond.name, out.status, out.solver, out.solve_time, time.perf_counter() - t0,
                          out.attempts, out.cert, out.report, out.reasons, out.notes, cond.d_min)


def _from_start(case: _Case, gamma, start: Certificate, out: FixedGainSolve) -> FixedGainSolve:
    """``out`` or, when better, the weaker-condition certificate ``start`` embedded under the case's
    condition (at γ when one is requested) or the SDP solved in the coordinates its P balances."""
    from ..verification import verify  # the verifier, loaded when a certificate is checked

    same = start.h_max == case.h_max and np.array_equal(start.gain(), case.F) and (gamma is None or start.gamma <= gamma)
    emb = embed_certificate(case.system, start, case.cond, d=case.d) if same else None
    if emb is None:
        return out
    cands = [emb]
    if gamma is not None:
        at = dataclasses.replace(emb[0], gamma=float(gamma))
        cands = [(at, verify(case.system, at, interior_samples=0))]
    r2 = solve_fixed_gain(case.system, case.plant, case.F, case.ctrl, case.h_max, case.d, gamma, case.cond,
                          chain=case.chain, eps=case.eps, T=balancing_of_state(emb[0].P, case.plant.n))
    out = out._replace(attempts=list(out.attempts) + list(r2.attempts))
    if r2.cert is not None:
        cands.append((r2.cert, r2.report))
    cert, rep = min((c for c in cands if c[1].certified), key=lambda c: c[0].gamma, default=(None, None))
    if cert is None or (out.cert is not None and out.cert.gamma <= cert.gamma):
        return out
    src = start.condition + (" (one-sided)" if case.cond.two_sided and start.d_min is None else "")
    tgt = case.cond.name + (f" (two-sided, {case.cond.d_min:g} ≤ ḣ ≤ {case.d:g})" if case.cond.two_sided else "")
    note = f"certified from the {src} certificate of this gain, embedded under {tgt} (γ {start.gamma:.6g})"
    return out._replace(cert=cert, report=rep, reasons=[], notes=out.notes + [note])


def _from_one_sided(case: _Case, gamma, refine: bool, out: FixedGainSolve) -> FixedGainSolve:
    """A two-sided case: ``out`` or, when better, the one-sided analysis of the same gain (ḣ ≤ d, the
    same condition otherwise) embedded into the two-sided form (:meth:`Condition.embed`, no solver):
    ḣ ∈ [d_min, d] is a subset of ḣ ≤ d, so the two-sided answer is never worse than the one-sided one,
    whatever the solver does with the larger SDP."""
    one = analyze(case.system, case.ctrl, case.h_max, case.d, gamma, condition=case.cond.one_sided(), chain=case.chain,
                  eps=case.eps, refine=refine)
    if one.certificate is None:
        return out
    return _from_start(case, gamma, one.certificate, out._replace(attempts=list(out.attempts) + list(one.attempts)))


def _from_larger_h(case: _Case, gamma, out: FixedGainSolve) -> FixedGainSolve:
    """When the SDP at a small ``h_max`` fails (the h_max⁻² coefficient dwarfs every other block), solve
    at larger delay bounds and verify that point at ``h_max``: the paper's conditions hold with the same
    matrices at every smaller h_max, and the verifier decides it for any condition."""
    from ..verification import verify  # the verifier, loaded when a certificate is checked

    attempts, solve_time, h_max = list(out.attempts), out.solve_time, case.h_max
    for h2 in sorted({max(10 * h_max, 1e-2), 1e-1, 1.0}):
        if h2 <= h_max:
            continue
        r2 = case.solve(gamma, h_max=h2)
        attempts += r2.attempts
        solve_time += r2.solve_time
        if r2.cert is None:
            continue
        c2 = r2.cert
        moved = Certificate.make(case.cond, h_max, c2.d, c2.gamma, c2.controller, c2.lk, dict(c2.extra, from_h_max=h2))
        rep = verify(case.system, moved, interior_samples=0)
        if rep.certified:  # the failed solve's γ is no estimate of this one: nothing to refine from it
            note = f"certified with the matrices of the h_max = {h2:g} solution (the SDP at h_max = {h_max:g} failed numerically)"
            return out._replace(cert=moved, report=rep, reasons=[], attempts=attempts, solve_time=solve_time,
                                gamma_solver=None, notes=out.notes + [note])
    return out._replace(attempts=attempts, solve_time=solve_time)


def _at_gamma(case: _Case, gamma: float, out: FixedGainSolve) -> FixedGainSolve:
    """A requested γ the min-γ solve did not certify: one margin SDP at that γ (:func:`._mingamma.certify_at`)."""

    c2, rep2, more = certify_at(case.system, case.plant, case.F, case.ctrl, case.h_max, case.d, case.cond, gamma,
                                chain=case.chain, eps=case.eps)
    out = out._replace(attempts=list(out.attempts) + list(more))
    if c2 is None:
        return out
    g = out.gamma_solver
    note = (f"certified at γ = {gamma:g} by a margin SDP at that γ (the min-γ solve's optimum {g:.6g} was above it: "
            f"an estimate, not a bound)" if g else f"certified at γ = {gamma:g} by a margin SDP at that γ")
    return out._replace(cert=c2, report=rep2, reasons=[], notes=out.notes + [note])


def _refine(case: _Case, out: FixedGainSolve) -> FixedGainSolve:
    """The min-γ result ``out`` of :func:`solve_fixed_gain`, bisected to tolerance where needed."""

    cert, g_solver = out.cert, out.gamma_solver
    tight = cert is not None and g_solver is not None and cert.gamma <= g_solver * (1 + GAMMA_RTOL)
    if tight or out.status in _solvers.INFEASIBLE or g_solver is None:
        return out
    c2, rep2, more, note = refine_min_gamma(case.system, case.plant, case.F, case.ctrl, case.h_max, case.d, case.cond,
                                            cert, g_solver, chain=case.chain, eps=case.eps)
    out = out._replace(attempts=list(out.attempts) + more,
                       solve_time=out.solve_time + sum(a.solve_time for a in more if math.isfinite(a.solve_time)),
                       notes=out.notes + [note] if note else out.notes)
    if c2 is not None and (cert is None or c2.gamma < cert.gamma):
        return out._replace(cert=c2, report=rep2, reasons=[])
    return out


def solve_fixed_gain(system, plant, F, ctrl, h_max, d, gamma, cond, *, chain=None, eps=EPS, T=None, rounds: int = 4,
                     cond_limit: float = 1e4, exact: bool = True) -> FixedGainSolve:
    """min γ² (or feasibility at γ) for a fixed gain, re-solved in balanced coordinates when needed.

    Round 1 solves in the given coordinates (``T``; None = the user's). When the point does not
    verify, the solver reports an inaccurate status, or P̃ has condition number > ``cond_limit``,
    the next round solves again in x = T x̃ with T = P^{-1/2} from the last point (see
    :func:`transform_system`). The best verified certificate (smallest γ) wins. ``exact=False``: every
    round's point is float-checked instead (:func:`certify_values`; no report), for candidates that are only
    ranked: the certificate is no proof until :func:`._certify.verified_certificate` says so.
    """
    best = None  # (cert, report)
    all_attempts, notes, count = [], [], SolveCount()
    last_reasons, status, solver, g_solver = ["no solve"], "no_solve", None, None
    condition = cond if isinstance(cond, Condition) else get_condition(cond, dof=ctrl.get("kind") == "dof", d=d)
    for k in range(max(1, rounds)):
        # the full fallback chain (the default one or a design's, DESIGN_CHAIN) on the first and last rounds
        # (SCS's rough point is enough to balance from); Clarabel alone in between, where re-balancing can
        # still help; a chain the caller chose, on every round
        default = chain is None or tuple(chain) == _solvers.DESIGN_CHAIN
        round_chain = chain if (not default or k in (0, rounds - 1)) else ("CLARABEL",)
        status, attempts, vals = _solve_round(plant, condition, eps, T, F, h_max, d, round_chain)
        cert, report, reasons = _certify_round(system, ctrl, vals, h_max, d, gamma, condition, status, attempts, T,
                                               exact)
        if cert is None and attempts and attempts[-1].solver == "CVXOPT" and status not in _solvers.INFEASIBLE \
                and not (reasons and reasons[0].startswith("minimum γ")):  # above a requested γ: Clarabel would agree
            # the size rule's CVXOPT point does not verify: this round again with Clarabel first
            all_attempts += attempts
            count.add(attempts)
            notes.append(f"a CVXOPT point ({status}) did not verify; solved again with Clarabel")
            status, attempts, vals = _solve_round(plant, condition, eps, T, F, h_max, d, round_chain, lead="CLARABEL")
            cert, report, reasons = _certify_round(system, ctrl, vals, h_max, d, gamma, condition, status, attempts, T,
                                                   exact)
        all_attempts += attempts
        count.add(attempts)
        solver = attempts[-1].solver if attempts else None
        if status in _solvers.INFEASIBLE:
            # a solver's status proves nothing: say what happened, not "infeasible"
            last_reasons = [f"the SDP solver found no feasible point for this gain ({status}, {solver}); "
                            f"a solver status is not a proof of infeasibility"]
            break
        gs = None if vals["gamma2"] is None else math.sqrt(max(vals["gamma2"], 0.0))
        g_solver = gs if gs is not None and (g_solver is None or gs < g_solver) else g_solver
        if cert is None:
            last_reasons = ([f"solver status {status}"] if status not in _solvers.SOLUTION_PRESENT else []) + reasons
        best = _better(best, cert, report, status)
        T = _next_transform(plant, F, vals.get("P"), T, k, cert is not None and status in _solvers.SOLUTION_PRESENT,
                            cond_limit)
        if T is None:
            break
    solve_time = sum(a.solve_time for a in all_attempts if math.isfinite(a.solve_time))
    if best is not None:
        return FixedGainSolve(best[0], best[1], [], status, solver, all_attempts, g_solver, solve_time, notes, count)
    return FixedGainSolve(None, None, last_reasons, status, solver, all_attempts, g_solver, solve_time, notes, count)


def _certify_round(system, ctrl, vals, h_max, d, gamma, condition, status, attempts, T, exact=True):
    """:func:`certify_values` of one round's point (None, None, [] after an infeasible status: nothing to check)."""
    if status in _solvers.INFEASIBLE:
        return None, None, []
    solver = attempts[-1].solver if attempts else None
    extra = {"solver": solver, "status": status, "coordinates": "balanced" if T is not None else "given"}
    return certify_values(system, ctrl, vals, h_max, d, gamma, condition, extra, exact=exact)


def _solve_round(plant, condition, eps, T, F, h_max, d, chain, lead=None):
    """(status, attempts, values in the user's coordinates) of one solve in coordinates x = T x̃."""
    prob = get_problem(plant if T is None else transform_system(plant, T), condition, eps)
    status, attempts = prob.solve(F, h_max, d, chain, lead=lead)
    vals = prob.values()
    return status, attempts, (vals if T is None or status in _solvers.INFEASIBLE else back_transform(vals, T))


def _better(best, cert, report, status):
    """(cert, report) of the smaller verified γ of ``best`` and this round's."""
    if cert is None:
        return best
    if status in _solvers.INACCURATE and report is not None:
        report.notes.append(f"solver status was {status}; the certificate verified regardless")
    return (cert, report) if best is None or cert.gamma < best[0].gamma * (1 - 1e-9) else best


def _next_transform(plant, F, P, T, k, solved, cond_limit):
    """The coordinates of the next round, or None to stop: stop once a cleanly solved, verified point
    has a well-conditioned P̃ (or P, in the user's coordinates); else balance on P (round 1 without a
    point: on a Lyapunov guess)."""
    if P is not None and P.shape[0] > plant.n:
        P = P[:plant.n, :plant.n]  # augmented-state P (e.g. [x; ∫x]): balance on its x(t) block
    Pt = None if P is None or T is None else T.T @ P @ T
    well = Pt is not None and np.all(np.isfinite(Pt)) and np.linalg.cond(0.5 * (Pt + Pt.T)) < cond_limit
    if solved and (well or (T is None and condition_number(P) < cond_limit)):
        return None
    if P is None and k == 0:
        P = lyapunov_guess(plant, F)
    return balancing_transform(P)


def min_gamma(system, controller, h_max, d=None, **kw) -> AnalysisResult:
    """Smallest certified γ for a fixed controller (one SDP); :func:`analyze` without ``gamma``.

    Parameters
    ----------
    system : System
    controller : Controller, array or dict
        As in :func:`analyze`.
    h_max : float
    d : float, optional
    **kw
        Further keywords of :func:`analyze`.

    Returns
    -------
    AnalysisResult
    """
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
          rtol: float = ANALYSIS_MAX_H_RTOL, **kw) -> MaxHResult:
    """Largest certified h_max at γ for a fixed controller.

    Brackets from ``h_start`` (doubling up or halving down), then bisects to relative width ``rtol``.
    LMI feasibility need not be monotone in h_max: the answer is the largest certified value met.

    Parameters
    ----------
    system : System
    controller : Controller, array or dict
        As in :func:`analyze`.
    gamma : float
        The γ to certify.
    d : float, optional
        Delay-rate bound.
    h_start, h_min, h_cap : float
        The first h_max tried and the limits of the bracket.
    rtol : float
        Relative width of the final bracket.
    **kw
        Further keywords of :func:`analyze`.

    Returns
    -------
    MaxHResult
        ``h_max`` (None when nothing was certified), its ``certificate`` and the ``history`` of every h tried.
    """
    hist = []
    best = None

    def ok(h):
        nonlocal best
        r = analyze(system, controller, h, d, gamma, **kw)
        hist.append((h, r.certified, r.gamma_solver))
        if r.certified and (best is None or h > best.h_max):
            best = r.certificate
        return r.certified

    b = largest_h(ok, h_start, grow=2.0, h_min=h_min, h_cap=h_cap, rtol=rtol)
    if b.lo is None:
        return MaxHResult(None, gamma, False, None, hist)
    if b.capped:
        return MaxHResult(b.lo, gamma, True, best, hist, note=f"certified up to the cap h_max = {b.lo}; larger values not tried")
    return MaxHResult(best.h_max if best else b.lo, gamma, True, best, hist)
