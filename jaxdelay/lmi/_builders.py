"""The cvxpy problems of the fixed-gain analysis: constraint helpers and :class:`AnalysisProblem`.

For a fixed gain F (or F̄ of a DOF controller) a condition's LMIs are linear in its LK matrices and
γ², so "min γ" is one SDP (docs/theory.md). The problem is built once per (plant, condition) with cvxpy
``Parameter`` s for F and the condition's coefficients (h_max⁻², 1 − d, …: DPP) and re-solved for new
values without recompiling (:func:`get_problem`). Nothing here verifies: see :mod:`._certify`.
"""
from __future__ import annotations

import cvxpy as cp
import numpy as np

from .._system import System
from ..types import LKPoint
from . import _solvers
from ._cache import cached
from .conditions import NUMPY, Condition, Ops, PaperCondition, omega
from ._conic import FixedGainData

EPS = 1e-7  # strictness margin: P, Q, R, S ⪰ εI and Ω̂ ⪯ −εI, so solver tolerance cannot flip a sign
CVX_OPS = Ops(cp.bmat, lambda r, c: np.zeros((r, c)), lambda k: np.eye(k), lambda h: h)  # h arrives as h_max⁻²


def sym_var(n, name):
    return cp.Variable((n, n), symmetric=True, name=name)


def lmi_le(M, eps):
    """M ⪯ −εI for a (symbolically) square cvxpy expression, symmetrised explicitly."""
    k = M.shape[0]
    return 0.5 * (M + M.T) << -eps * np.eye(k)


def positive_definite(eps, *mats):
    """M ⪰ εI for each Lyapunov–Krasovskii matrix given (None, i.e. no Q, is skipped)."""
    return [M >> eps * np.eye(M.shape[0]) for M in mats if M is not None]


def vertex_lmis(plant, F, P, Q, R, S, h_inv2, gamma2, one_minus_d, eps, shift=None):
    """Ω̂ ⪯ −εI at every vertex of ``plant``: Theorem 1 when Q is given, else Corollary 1.

    ``h_inv2`` is h_max⁻² and ``one_minus_d`` is 1 − d (Parameters or numbers), as CVX_OPS expects.
    """
    d = None if Q is None else 1 - one_minus_d
    return [lmi_le(omega(plant.vertex(i), F, P, Q, R, S, h_inv2, gamma2, d, shift=shift, ops=CVX_OPS), eps)
            for i in range(plant.n_vertices)]


def as_condition(condition, dof: bool = False) -> Condition:
    """A Condition from a Condition or the legacy ``rate_bound`` flag (True: Theorem 1, False: Corollary 1)."""
    if isinstance(condition, Condition):
        return condition
    return PaperCondition(rate_bound=bool(condition), dof=dof)


def condition_lmis(plant, condition: Condition, F, lk, coef, gamma2, eps, shift=None):
    """The condition's constraints in cvxpy: its positivity blocks ⪰ εI and, at every vertex of
    ``plant``, its negative blocks ⪯ −εI."""
    cons = [lmi_ge(M, eps) for _, M in condition.positive(lk, CVX_OPS)]
    for i in range(plant.n_vertices):
        cons += [lmi_le(M, eps) for _, M in condition.negative(plant.vertex(i), F, lk, coef, gamma2, shift=shift, ops=CVX_OPS)]
    return cons


def lmi_ge(M, eps):
    """M ⪰ εI (symmetrised explicitly when M is not a symmetric variable)."""
    k = M.shape[0]
    if isinstance(M, cp.Variable) and M.is_symmetric():
        return M >> eps * np.eye(k)
    return 0.5 * (M + M.T) >> eps * np.eye(k)


def fixed_gain_parameters(plant: System, cond):
    """The gain ``F`` and the condition's coefficients as DPP ``Parameter`` s, and its LK matrices as
    variables: what every fixed-gain problem of a condition is built from (:class:`AnalysisProblem`,
    :class:`jaxdelay.lmi._mingamma.MarginProblem`)."""
    F = cp.Parameter((plant.m, plant.p), name="F")
    signs = cond.coefficient_signs()
    probe = cond.coefficients(1.0, 0.5 if cond.rate_bound else None, NUMPY)
    coef = {k: cp.Parameter(nonneg=signs.get(k, False), name=k) for k in probe}
    lk = {v.name: cp.Variable(v.shape(plant.n), symmetric=v.symmetric, name=v.name) for v in cond.variables()}
    return F, coef, lk


def set_fixed_gain(F_param, coef, cond, F, h_max: float, d: float | None):
    """Load a gain and the coefficients of (h_max, d) into :func:`fixed_gain_parameters`' parameters."""
    F_param.value = np.asarray(F, dtype=float)
    for k, v in cond.coefficients(float(h_max), d if cond.rate_bound else None, NUMPY).items():
        coef[k].value = float(v)


class AnalysisProblem:
    """min γ² s.t. a condition's LMIs at every vertex, F fixed (default: Theorem 1 / Corollary 1).

    Built once per (plant, condition). :meth:`solve` hands Clarabel the SDP as conic data
    (:class:`~jaxdelay.lmi._conic.FixedGainData`: no canonicalisation) when Clarabel leads the chain;
    when Clarabel fails on it, or another solver leads, the same SDP stated in cvxpy (built on first use,
    with the gain and the coefficients h_max⁻², 1 − d, … as DPP ``Parameter`` s, re-solved for new
    values without recompiling) goes through the chain.
    """

    def __init__(self, plant: System, condition, eps: float = EPS):

        self.condition = cond = as_condition(condition)
        self.plant, self.rate_bound, self.eps = plant, cond.rate_bound, eps
        self.conic = FixedGainData(plant, cond, eps)
        self._cvx = None
        self._point = None

    def _statement(self):
        """(F, coef, lk, γ², problem): the cvxpy statement, built once."""
        if self._cvx is None:
            F, coef, lk = fixed_gain_parameters(self.plant, self.condition)
            gamma2 = cp.Variable(nonneg=True, name="gamma2")
            cons = condition_lmis(self.plant, self.condition, F, lk, coef, gamma2, self.eps)
            problem = cp.Problem(cp.Minimize(gamma2), cons)
            assert problem.is_dcp(dpp=True)
            self._cvx = (F, coef, lk, gamma2, problem)
        return self._cvx

    @property
    def problem(self) -> cp.Problem:
        """The cvxpy statement (built on first use)."""
        return self._statement()[-1]

    def solve(self, F, h_max: float, d: float | None = None, chain=None, lead: str | None = None):
        """Solve at gain F and (h_max, d) along ``chain`` (``lead``: the first solver on the conic data, None for
        the size rule of :func:`~jaxdelay.lmi._solvers.lead_solver`). Returns (status, attempts)."""
        F = np.asarray(F, dtype=float)
        chain = list(chain) if chain else _solvers.default_chain()
        coef = self.condition.coefficients(float(h_max), d if self.rate_bound else None, NUMPY)
        data = self.conic.data(F, coef) if chain and chain[0] == "CLARABEL" else None
        if data is None:
            status, attempts = _solvers.solve(self._loaded(F, h_max, d), chain)
            self._point = self._read(F)
            return status, attempts
        status, attempts, pt = _solvers.solve_data(data, chain, lambda: (self._loaded(F, h_max, d), lambda: self._read(F)),
                                                   lead=lead, rescaled=lambda: self.conic.data(F, coef, scaled=True))
        if isinstance(pt, np.ndarray):  # NaN entries stay: the certification says the solver returned NaN
            mats, g2 = self.conic.unpack(pt)
            pt = LKPoint({k: mats.get(k) for k in ("P", "Q", "R", "S")} | mats, g2, F)
        self._point = pt if pt is not None else LKPoint({k: None for k in ("P", "Q", "R", "S")}, None, F)
        return status, attempts

    def _loaded(self, F, h_max, d) -> cp.Problem:
        F_param, coef, _, _, problem = self._statement()
        set_fixed_gain(F_param, coef, self.condition, F, h_max, d)
        return problem

    def _read(self, F) -> LKPoint:
        """The cvxpy statement's point (None entries where it returned none)."""
        _, _, lk, gamma2, _ = self._statement()

        def val(x):
            return None if x is None or x.value is None else np.array(x.value, dtype=float)
        mats = {k: val(lk.get(k)) for k in ("P", "Q", "R", "S")} | {k: val(v) for k, v in lk.items()}
        return LKPoint(mats, None if gamma2.value is None else float(gamma2.value), np.array(F, dtype=float))

    def point(self) -> LKPoint:
        """The point of the last :meth:`solve` (None entries where it returned none)."""
        if self._point is None:
            raise RuntimeError("AnalysisProblem.point() before solve()")
        return self._point

    def values(self):
        """The point as a dict name → matrix plus ``gamma2`` (what the descent and certify_values take)."""
        return self.point().values()


def get_problem(plant: System, condition, eps: float = EPS) -> AnalysisProblem:
    """One compiled problem per (plant matrices, condition, ε) in this process (``condition``: a
    Condition, or the legacy rate-bound flag)."""
    return cached(AnalysisProblem, plant, as_condition(condition), eps)
