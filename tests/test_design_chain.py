"""The fixed-gain SDPs inside a design use :data:`jaxdelay.lmi._solvers.DESIGN_CHAIN`: SCS only where
Clarabel returned no point (after an inaccurate status its point is kept whatever SCS says); ``analyze``
keeps the full chain. Faults are injected as in test_robust_solvers.py: ``cvxpy.Problem.solve`` for the
cvxpy statement (``inject`` sends the analyses there, as when Clarabel fails on the conic data), and
``clarabel.DefaultSolver`` for Clarabel on the conic data (``inject_direct``)."""
import clarabel
import cvxpy as cp
import numpy as np
import pytest

from jaxdelay import load_system
from jaxdelay.lmi import _cache, _solvers
from jaxdelay.lmi.analysis import analyze, solve_fixed_gain
from jaxdelay.certificate import sof_controller
from jaxdelay.verification import verify

REAL_SOLVE = cp.Problem.solve
F3 = np.array([[-0.3704, -1.2470]])
H = 0.5


@pytest.fixture(autouse=True)
def fresh_cache():
    _cache.clear()
    yield
    _cache.clear()


def inject(monkeypatch, fault, solvers):
    """``fault(problem, real)`` instead of the solve, for the solvers named; returns the solvers called."""
    calls = []

    def fake(self, *a, **kw):
        name = kw.get("solver")
        calls.append(name)
        real = lambda: REAL_SOLVE(self, *a, **kw)
        return fault(self, real) if name in solvers else real()

    monkeypatch.setattr(cp.Problem, "solve", fake)
    monkeypatch.setattr(_solvers, "_solve_scs", lambda problem, **kw: problem.solve(solver="SCS", **kw))
    from jaxdelay.lmi._conic import FixedGainData
    monkeypatch.setattr(FixedGainData, "data", lambda self, F, coef: None)  # the cvxpy statement
    return calls


REAL_CLARABEL = clarabel.DefaultSolver


def inject_direct(monkeypatch, status):
    """Every Clarabel solve (on conic data, and cvxpy's) reports ``status`` with its real point; returns
    the number of Clarabel solves."""
    calls = []

    class Solution:
        def __init__(self, sol):
            self._sol, self.status = sol, status

        def __getattr__(self, name):
            return getattr(self._sol, name)

    class Fake:
        def __init__(self, *a):
            self.real = REAL_CLARABEL(*a)

        def solve(self):
            calls.append(1)
            return Solution(self.real.solve())

    monkeypatch.setattr(clarabel, "DefaultSolver", Fake)
    return calls


def inaccurate(problem, real):
    out = real()
    problem._status = cp.OPTIMAL_INACCURATE
    return out


def error(problem, real):
    raise cp.error.SolverError("injected")


def fixed_gain(chain):
    s = load_system("paper:3")
    return s, solve_fixed_gain(s, s, F3, sof_controller(F3), H, None, None, "corollary1", chain=chain, rounds=1)


def test_design_chain_skips_scs_after_an_inaccurate_point(monkeypatch):
    calls = inject(monkeypatch, inaccurate, {"CLARABEL"})
    s, out = fixed_gain(_solvers.DESIGN_CHAIN)
    assert "SCS" not in calls and [a.solver for a in out.attempts] == ["CLARABEL"]
    assert out.status == cp.OPTIMAL_INACCURATE
    assert out.cert is not None and verify(s, out.cert).certified  # Clarabel's point, verified regardless


def test_full_chain_still_tries_scs_after_an_inaccurate_point(monkeypatch):
    """What ``analyze`` runs (chain None = the default chain) is unchanged: SCS after the inaccurate status,
    whose point is not the one kept."""
    calls = inject(monkeypatch, inaccurate, {"CLARABEL"})
    s = load_system("paper:3")
    r = analyze(s, F3, H, refine=False)
    assert "SCS" in calls and r.attempts[0].status == cp.OPTIMAL_INACCURATE
    assert any(a.solver == "SCS" for a in r.attempts)


def test_design_chain_falls_back_to_scs_when_clarabel_returns_no_point(monkeypatch):
    calls = inject(monkeypatch, error, {"CLARABEL"})
    s, out = fixed_gain(_solvers.DESIGN_CHAIN)
    assert calls == ["CLARABEL", "SCS"]
    assert [a.solver for a in out.attempts] == ["CLARABEL", "SCS"]  # named SCS in the record
    assert out.attempts[0].status == "solver_error" and out.attempts[1].status in ("optimal", "optimal_inaccurate")
    assert out.cert is not None and verify(s, out.cert).certified


def test_design_start_certificates_use_the_design_chain(monkeypatch):
    """_cert_start (every start of a design) passes DESIGN_CHAIN: under an inaccurate Clarabel, no SCS."""
    from jaxdelay.synthesis import _warm
    from jaxdelay.types import SolveCount

    calls = inject(monkeypatch, inaccurate, {"CLARABEL"})
    s = load_system("paper:3")
    c, _ = _warm._cert_start(s, s, F3, False, H, None, "corollary1", SolveCount())
    assert c is not None and "SCS" not in calls and "CLARABEL" in calls


def test_design_chain_on_conic_data_keeps_an_inaccurate_clarabel_point(monkeypatch):
    """Clarabel on the conic data says AlmostSolved (optimal_inaccurate): the design chain tries the
    congruence-scaled rows of the same data, then restates the SDP in cvxpy for Clarabel once more (a
    different statement can succeed) but runs no SCS, and the first inaccurate point is kept and verified."""
    calls = inject_direct(monkeypatch, "AlmostSolved")
    scs = []
    monkeypatch.setattr(_solvers, "_solve_scs", lambda problem, **kw: scs.append(1))
    s, out = fixed_gain(_solvers.DESIGN_CHAIN)
    # plain rows, scaled rows, cvxpy statement
    assert [a.solver for a in out.attempts] == ["CLARABEL"] * 3 and len(calls) == 3 and not scs
    assert out.status == cp.OPTIMAL_INACCURATE
    assert out.cert is not None and verify(s, out.cert).certified


def test_design_chain_on_conic_data_falls_back_to_scs_when_clarabel_fails(monkeypatch):
    """Clarabel fails on the conic data (plain and congruence-scaled rows) and on the cvxpy statement: SCS
    (the design chain's SCS_IF_NO_POINT) gets the cvxpy statement, and its point verifies."""
    inject_direct(monkeypatch, "NumericalError")
    s, out = fixed_gain(_solvers.DESIGN_CHAIN)
    assert [a.solver for a in out.attempts] == ["CLARABEL", "CLARABEL", "CLARABEL", "SCS"]
    assert out.attempts[0].status == out.attempts[1].status == out.attempts[2].status == "solver_error"
    assert out.cert is not None and verify(s, out.cert).certified
