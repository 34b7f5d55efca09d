"""Continuation in h_max inside a SOF design (:func:`jaxdelay.synthesis._sof._design_sof_h`): a poor
design at h_max is replaced by one walked up from a smaller h_max when that certifies a smaller γ."""
import types

import numpy as np
import pytest

from jaxdelay import load_system
from jaxdelay.synthesis import _along_h, _sof, _warm, design
from jaxdelay import DelayBounds, Problem, Static
from jaxdelay.synthesis._options import DesignOptions
from jaxdelay.types import SolveCount
from jaxdelay.verification import verify

EX2 = load_system("paper:2")


@pytest.fixture(scope="module")
def low():
    r = design(EX2, 0.3, max_iter=10, starts=1)
    assert r.certified
    return r


def test_walk_up_ends_at_h_max_with_a_verified_certificate(low):
    steps, count = [], SolveCount()
    c = _sof._walk_designs_up(EX2, low.certificate, 0.3, 0.42, None, None, DesignOptions(max_iter=6), count, steps)
    assert c is not None and c.h_max == pytest.approx(0.42) and verify(EX2, c).certified
    hs = [h for h, _ in steps]
    assert hs == sorted(hs) and hs[-1] == pytest.approx(0.42) and len(hs) >= _sof.H_UP_STEPS
    assert count.sdp > 0


def test_poor_needs_exploration_and_no_reached_target():
    res = lambda cert, ok=True, starts=1: types.SimpleNamespace(certificate=cert, certified=ok,
                                                                 start={"certified_starts": starts})
    opts = DesignOptions()
    assert _sof._poor(EX2, res(None, False), 0.5, None, opts) == (True, None)
    assert _sof._poor(EX2, res(None, False), 0.5, None, opts.with_(explore=False)) == (False, None)


def test_poor_compares_gamma_with_the_lower_bound(low):
    opts = DesignOptions(starts=3)
    r = types.SimpleNamespace(certificate=low.certificate, certified=True, start={"certified_starts": 1})
    poor, gap = _sof._poor(EX2, r, 0.3, None, opts)
    assert gap is not None and gap > 0 and poor == (gap > _sof.POOR_GAP)
    assert _sof._poor(EX2, r, 0.3, 100.0, opts) == (False, None)  # the requested γ was reached
    r.start = {"certified_starts": 3}  # every start certified: the start search did not struggle
    assert _sof._poor(EX2, r, 0.3, None, opts)[0] is False


def test_poor_design_is_continued_and_never_worse(monkeypatch):
    """_poor says poor at h_max only: the design at the first H_BACK fraction is walked up; the result is
    the better of both, verified at h_max, with the record in extra["h_continuation"]."""
    h = 0.45
    plain = design(EX2, h, max_iter=8, starts=1)
    real = _sof._poor
    monkeypatch.setattr(_sof, "_poor", lambda s, r, hh, g, o, **kw: (True, 0.5) if hh == h else (False, 0.0))
    r = design(EX2, h, max_iter=8, starts=1)
    monkeypatch.setattr(_sof, "_poor", real)
    rec = r.extra["h_continuation"]
    assert [p["h_max"] for p in rec["probes"]] == [pytest.approx(h * _sof.H_BACK[0])]
    assert rec["steps"] and rec["steps"][-1][0] == pytest.approx(h)
    assert r.certified and r.certificate.h_max == h and verify(EX2, r.certificate).certified
    assert r.gamma <= plain.gamma * (1 + 1e-9)
    assert (rec["gamma"] is not None) == any("continued in h_max" in n for n in r.notes)


def test_warm_T_only_for_the_warm_certificates_own_gain(low):
    c = low.certificate
    T = _warm._warm_T(c, c.gain(), EX2)
    assert T is not None and np.allclose(T.T @ c.P @ T, np.eye(EX2.n), atol=1e-6)
    assert _warm._warm_T(c, 2 * c.gain(), EX2) is None
    assert _warm._warm_T(None, c.gain(), EX2) is None


def _fake_result(h, gamma, cert_gamma=None):
    from jaxdelay.synthesis._result import DesignResult

    cert = None if gamma is None else types.SimpleNamespace(gamma=gamma, h_max=h)
    return DesignResult(gamma is not None, gamma, h, None, cert, 3, [], "certified" if gamma else "not_certified", 0.0,
                        None, [], "default", solves=SolveCount(2, 2))


def test_designs_along_h_minimise_and_explore_when_the_warm_start_fails(monkeypatch):
    """design_max_h's designs minimise γ (no γ target: a design stopped at the first γ <= gamma left no
    margin for the next h_max), and a failed warm-started (non-exploring) design is redone exploring."""
    calls = []

    def fake(problem, options):
        h, gamma = problem.h_max, problem.gamma
        calls.append((h, gamma, options.explore))
        if h <= 1.0:
            return _fake_result(h, 0.09)
        return _fake_result(h, 0.11 if not options.explore else 0.095)  # only the exploring design reaches γ

    monkeypatch.setattr(_along_h, "run_design", fake)
    run = _along_h._DesignsAlongH(Problem(EX2, Static(), DelayBounds(1.0), gamma=0.1), DesignOptions(), None)
    assert run(1.0) and calls[-1] == (1.0, None, True)
    assert run(1.5)
    assert calls[-2:] == [(1.5, None, False), (1.5, None, True)]
    assert run.best.h_max == 1.5 and run.iters == 9 and run.count.sdp == 6
    assert run(0.5) and calls[-1] == (0.5, None, False)  # the warm start certified: no second design


def test_continue_up_grows_its_step_while_designs_certify(monkeypatch):
    """Past the bracket, the step doubles after each certified design and halves after a failure: with
    everything up to 1.3 certifiable it gets within a few rtol of 1.3 in at most CONTINUATION_STEPS designs."""
    hs = []

    def fake(problem, options):
        h = problem.h_max
        hs.append(h)
        return _fake_result(h, 0.09 if h <= 1.3 else None)

    monkeypatch.setattr(_along_h, "run_design", fake)
    run = _along_h._DesignsAlongH(Problem(EX2, Static(), DelayBounds(1.0), gamma=0.1), DesignOptions(), None)
    assert run(1.0)
    hs.clear()
    hi = run.continue_up(1.02, 0.01, 100.0)
    assert 1.25 < run.best.h_max <= 1.3 and hi > 1.3
    assert len(set(hs)) <= _along_h.CONTINUATION_STEPS  # (a failed warm design is redone exploring: two calls)
    assert hs[1] / hs[0] > 1.03  # the second step is larger than the first (2·rtol)


def _fake_probe(gamma_of_k):
    """A _RayProbe whose fixed-gain analysis is ``gamma_of_k`` (None: not certified); records the probed k."""
    from jaxdelay.synthesis._ray import _RayProbe

    p = _RayProbe.__new__(_RayProbe)
    p.certs, p.tried, p.probed = {0: types.SimpleNamespace(gamma=gamma_of_k(0))}, {0}, []

    def at(k):
        if k not in p.tried:
            p.tried.add(k)
            p.probed.append(k)
            g = gamma_of_k(k)
            if g is not None:
                p.certs[k] = types.SimpleNamespace(gamma=g)
        return p.certs.get(k)

    p.at = at
    return p


def test_fine_climb_finds_a_narrow_shallow_valley_the_coarse_one_misses():
    # Example 1's shape at h_max 1.35: γ falls by < 0.1 % over a quarter decade, ×√10 does not certify
    valley = lambda k: None if k >= 1 else 0.1001 - 4e-5 * k
    coarse, fine = _fake_probe(valley), _fake_probe(valley)
    assert coarse.climb(0) == 0
    assert fine.climb(0, fine=True) == 0.75
    assert fine.probed[:3] == [1, 0.5, 0.75] and fine.certs[0.75].gamma < fine.certs[0].gamma


def test_fine_climb_goes_down_when_up_does_not_help_and_stops_at_the_step_floor():
    up_fails = lambda k: 0.2 if k > 0 else 0.1 + 1e-4 * (k + 3) ** 2
    p = _fake_probe(up_fails)
    k = p.climb(0, fine=True)
    assert k == -3 and all(abs(j) % 0.25 == 0 for j in p.probed)
    assert {0.25, 0.5, 1} <= set(p.probed)  # the finer steps were tried up before going down
