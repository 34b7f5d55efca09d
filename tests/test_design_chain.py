"""The fixed-gain SDPs inside a design use :data:`jaxdelay.lmi._solvers.DESIGN_CHAIN`: SCS only where
Clarabel returned no point (after an inaccurate status its point is kept whatever SCS says); ``analyze``
keeps the full chain. Faults are injected as in test_robust_solvers.py (``cvxpy.Problem.solve``)."""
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
    from jaxdelay.synthesis import _design
    from jaxdelay.types import SolveCount

    calls = inject(monkeypatch, inaccurate, {"CLARABEL"})
    s = load_system("paper:3")
    c, _ = _design._cert_start(s, s, F3, False, H, None, "corollary1", SolveCount())
    assert c is not None and "SCS" not in calls and "CLARABEL" in calls
