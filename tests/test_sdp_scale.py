"""The SDP solver by size (issue 28): the size rule and its setting, the fallbacks, CVXOPT's certificates
against Clarabel's, the conic forms handed to CVXOPT and SCS, and the memory budget's refusal."""
import math

import numpy as np
import pytest

from jaxdelay import _defaults
from jaxdelay.errors import InputError
from jaxdelay.lmi import _backends, _solvers
from jaxdelay.lmi._conic import FixedGainData, sdp_shape
from jaxdelay.lmi.analysis import analyze, max_h
from jaxdelay.lmi.conditions import NUMPY, get_condition

CUT = _defaults.SDP_CVXOPT_FROM_CONE


def plant(n=3, seed=1):
    """The bench section's 2-vertex plant (open-loop stable with margin 1, small delayed term): the zero gain's
    analysis at h_max = 0.3 is far inside the feasible set (γ is set by the plant, not by a boundary)."""
    from benchmarks.sections.scale import scale_plant

    return scale_plant(n, seed=seed)[0]


F0 = np.zeros((1, 2))


# ------------------------------------------------------------------------------------------ the size rule

def test_size_rule_picks_by_the_largest_block(monkeypatch):
    monkeypatch.delenv(_solvers.SOLVER_SETTING, raising=False)
    small, big = [("psd", 4), ("psd", CUT - 1), ("nonneg", 1)], [("psd", 4), ("psd", CUT), ("nonneg", 1)]
    assert _solvers.lead_solver(small, ["CLARABEL", "SCS"]) == "CLARABEL"
    assert _solvers.lead_solver(big, ["CLARABEL", "SCS"]) == "CVXOPT"
    assert _solvers.lead_solver(big, ["SCS"]) == "SCS"             # a chain another solver leads is the caller's
    monkeypatch.setenv(_solvers.SOLVER_SETTING, "clarabel")
    assert _solvers.lead_solver(big, ["CLARABEL"]) == "CLARABEL"
    monkeypatch.setenv(_solvers.SOLVER_SETTING, "CVXOPT")
    assert _solvers.lead_solver(small, ["CLARABEL"]) == "CVXOPT"
    monkeypatch.setenv(_solvers.SOLVER_SETTING, "mosek")
    with pytest.raises(InputError, match=_solvers.SOLVER_SETTING):
        _solvers.lead_solver(small, ["CLARABEL"])


def test_analysis_and_descent_step_use_the_rule(monkeypatch):
    """A 3-state analysis and a descent step go to CVXOPT with the setting, Clarabel without (their blocks are
    below the threshold): the first attempt's solver says which, and both certify."""
    s = plant()
    monkeypatch.setenv(_solvers.SOLVER_SETTING, "auto")
    r = analyze(s, F0, 0.3)
    assert r.certified and r.attempts[0].solver == "CLARABEL"
    monkeypatch.setenv(_solvers.SOLVER_SETTING, "cvxopt")
    r = analyze(s, F0, 0.3)
    assert r.certified and r.attempts[0].solver == "CVXOPT" and r.attempts[0].iterations > 0

    # the default descent's step (the same conic-data path), linearised at the certificate's point
    from jaxdelay.lmi import DESIGN_CHAIN
    from jaxdelay.synthesis._steps import LinearizedStep

    vals = r.certificate.point.values()
    for how, lead in (("auto", "CLARABEL"), ("cvxopt", "CVXOPT")):
        monkeypatch.setenv(_solvers.SOLVER_SETTING, how)
        step = LinearizedStep(s, False)
        step.set(s, F0, vals["P"], vals["S"], 0.3, None, 1.0, gamma2_cap=2 * r.gamma ** 2)
        status, attempts = step.solve(list(DESIGN_CHAIN))
        assert attempts[0].solver == lead and status == "optimal"
        assert step.values()["gamma2"] <= r.gamma ** 2 * (1 + 1e-6)   # the step's point keeps γ (never rises)


# ------------------------------------------------------------------------------------------ fallbacks

def test_solver_error_falls_back_to_clarabel(monkeypatch):
    monkeypatch.setenv(_solvers.SOLVER_SETTING, "cvxopt")
    monkeypatch.setattr(_backends, "solve_cvxopt",
                        lambda data, options=None: _backends.Raw("solver_error", None, 0.0, None, None, error="planted"))
    r = analyze(plant(), F0, 0.3)
    assert [a.solver for a in r.attempts[:2]] == ["CVXOPT", "CLARABEL"]
    assert r.attempts[0].error == "planted" and r.certified


def test_point_that_does_not_verify_is_solved_again_by_clarabel(monkeypatch):
    """CVXOPT 'optimal' with a point that is not a certificate (every LK matrix zero): the round is solved
    again with Clarabel first, and the analysis certifies the γ Clarabel alone certifies."""
    s = plant()
    monkeypatch.setenv(_solvers.SOLVER_SETTING, "clarabel")
    ref = analyze(s, F0, 0.3)
    monkeypatch.setenv(_solvers.SOLVER_SETTING, "cvxopt")
    bad = lambda data, options=None: _backends.Raw("optimal", np.zeros(data.A.shape[1]), 0.0, 1, 0.0)
    monkeypatch.setattr(_backends, "solve_cvxopt", bad)
    r = analyze(s, F0, 0.3)
    assert r.certified and any("did not verify" in n for n in r.notes)
    assert "CLARABEL" in [a.solver for a in r.attempts]
    assert r.gamma == pytest.approx(ref.gamma, rel=1e-6)


# ------------------------------------------------------------------------------------------ CVXOPT vs Clarabel

@pytest.mark.parametrize("condition", [None, "wirtinger"])
def test_cvxopt_certificate_matches_clarabel(monkeypatch, condition):
    """Far inside the feasible set the two solvers' certified γ agree to 1e-4 (both are optima of the same SDP,
    to CVXOPT's reltol 1e-6 on γ², plus the verifier's γ bumps); each certificate passed the exact verifier."""
    from jaxdelay.verification import verify

    s = plant()
    out = {}
    for how in ("clarabel", "cvxopt"):
        monkeypatch.setenv(_solvers.SOLVER_SETTING, how)
        r = analyze(s, F0, 0.3, condition=condition)
        assert r.certified, (how, r.reasons)
        assert r.attempts[0].solver == how.upper()
        assert verify(s, r.certificate, interior_samples=0).certified
        out[how] = r.gamma
    assert out["cvxopt"] == pytest.approx(out["clarabel"], rel=1e-4)


def test_cvxopt_max_h_matches_clarabel(monkeypatch):
    """The largest certified h_max at a γ twice the h = 0.3 optimum: a bisection, so the two agree to its
    bracket (rtol 1e-2 here) and a margin for the two solvers' last probes: 5 %."""
    s = plant()
    gamma = 2 * analyze(s, F0, 0.3).gamma
    out = {}
    for how in ("clarabel", "cvxopt"):
        monkeypatch.setenv(_solvers.SOLVER_SETTING, how)
        out[how] = max_h(s, F0, gamma, h_start=0.3, rtol=1e-2)
        assert out[how].certified
    assert out["cvxopt"].h_max == pytest.approx(out["clarabel"].h_max, rel=5e-2)


# ------------------------------------------------------------------------------------------ the conic forms

def _svec_to_mat(v, k):
    M = np.zeros((k, k))
    t = 0
    for j in range(k):
        for i in range(j + 1):
            M[i, j] = M[j, i] = v[t] if i == j else v[t] / math.sqrt(2.0)
            t += 1
    return M


def _data():
    s = plant(n=2)
    cond = get_condition(None, d=None)
    return FixedGainData(s, cond, 1e-7).data(np.array([[0.3, -0.2]]), cond.coefficients(0.3, None, NUMPY))


def _clarabel_blocks(data, x):
    """The PSD blocks b − A x of Clarabel's form as matrices (the reference)."""
    slack, out, r = data.b - data.A @ x, [], 0
    for kind, k in data.cones:
        size = k * (k + 1) // 2 if kind == "psd" else k
        if kind == "psd":
            out.append(_svec_to_mat(slack[r:r + size], k))
        r += size
    return out


def test_cvxopt_form_gives_the_same_matrices():
    data = _data()
    x = np.random.default_rng(3).normal(size=data.A.shape[1])
    G, h, dims = _backends.cvxopt_form(data)
    s = h - G @ x
    r = dims["l"] + sum(dims["q"])
    for k, ref in zip(dims["s"], _clarabel_blocks(data, x)):
        L = s[r:r + k * k].reshape((k, k), order="F")
        np.testing.assert_allclose(np.tril(L), np.tril(ref), atol=1e-12)
        assert np.all(np.triu(L, 1) == 0)
        r += k * k


def test_scs_form_gives_the_same_matrices_and_tightens():
    data = _data()
    x = np.random.default_rng(4).normal(size=data.A.shape[1])
    A, b, cone = _backends.scs_form(data, tighten=0.25)
    s = b - A @ x
    r = cone["l"] + sum(cone["q"])
    for k, ref in zip(cone["s"], _clarabel_blocks(data, x)):
        M, t = np.zeros((k, k)), 0
        for c in range(k):
            for rr in range(c, k):
                M[rr, c] = M[c, rr] = s[r + t] if rr == c else s[r + t] / math.sqrt(2.0)
                t += 1
        np.testing.assert_allclose(M, ref - 0.25 * np.eye(k), atol=1e-12)
        r += t


# ------------------------------------------------------------------------------------------ memory

def test_shape_is_the_data_built():
    s = plant(n=3)
    for name in (None, "wirtinger"):
        cond = get_condition(name, d=None)
        data = FixedGainData(s, cond, 1e-7).data(F0, cond.coefficients(0.3, None, NUMPY))
        unknowns, cones = sdp_shape(s, cond, 0.3, None)
        assert unknowns == data.A.shape[1]
        assert sorted(cones) == sorted(data.cones)


def test_memory_refusal_is_one_line(monkeypatch, cli, tmp_path):
    import jaxdelay as jd

    s = plant()
    monkeypatch.setenv(_solvers.MEMORY_SETTING, "1e-6")
    with pytest.raises(InputError, match=r"would need about .* GiB, over the budget of .*JAXDELAY_SDP_MEMORY_GB") as e:
        analyze(s, F0, 0.3)
    assert "\n" not in str(e.value)
    with pytest.raises(InputError, match="design step .*JAXDELAY_SDP_MEMORY_GB"):
        jd.design(jd.Problem(s, jd.Static(), jd.DelayBounds(h_max=0.3)), method=jd.Descent(max_iter=1, starts=1))
    code, out, err = cli("analyze", "paper:2", "--gain", "[[-151.5769, 36.6976]]", "--hmax", "0.51")
    assert code == 2 and err.count("\n") == 1 and _solvers.MEMORY_SETTING in err and "Traceback" not in err
    monkeypatch.setenv(_solvers.MEMORY_SETTING, "lots")
    with pytest.raises(InputError, match="positive number of GiB"):
        analyze(s, F0, 0.3)


def test_memory_estimates_grow_as_the_solvers_do():
    """Clarabel's estimate grows as the square of its dense k(k+1)/2 blocks (~k⁴), CVXOPT's as G (k² rows)."""
    c1, c2 = [("psd", 40)], [("psd", 80)]
    clar = _solvers.memory_estimate(100, c2, "CLARABEL") / _solvers.memory_estimate(100, c1, "CLARABEL")
    cvx = _solvers.memory_estimate(100, c2, "CVXOPT") / _solvers.memory_estimate(100, c1, "CVXOPT")
    assert 14 < clar < 17 and 3 < cvx < 4.1


def test_sdp_starts_counts_a_fallback_once():
    a = lambda name: _solvers.Attempt(name, "optimal", 0.0, 0.0)
    assert _solvers.sdp_starts([a("CVXOPT"), a("CLARABEL"), a("SCS")]) == 1
    assert _solvers.sdp_starts([a("CLARABEL"), a("SCS"), a("CVXOPT"), a("CVXOPT")]) == 3


def test_bench_growth_exponent_and_table():
    """The section's fit of time ∝ n^k over n = 8…24 (rows outside ignored) recovers k of exact power laws."""
    from benchmarks.sections import scale

    rows = [{"function": "analysis paper", "size": n, "jax_s": 2e-3 * n ** 3, "loop_s": 1e-4 * n ** 5}
            for n in (4, 8, 12, 16, 24)]
    rows[0]["jax_s"] = 100.0   # n = 4 is outside the fit
    kp, kb = scale.growth(rows)
    assert kp == pytest.approx(3.0, abs=1e-9) and kb == pytest.approx(5.0, abs=1e-9)
    table = scale.markdown(rows + [{"function": "growth exponent paper", "size": "8-24", "jax_s": kp, "loop_s": kb}])
    assert "| analysis paper | 24 |" in table and "k = 3.00" in table and "k = 5.00" in table


def test_bench_capped_baseline_is_a_per_iteration_ratio():
    """A baseline stopped after a few Clarabel iterations is shown per iteration with its cap, never as a time ratio."""
    from benchmarks.sections import scale

    row = {"function": "analysis wirtinger", "size": 16, "jax_s": 45.0, "loop_s": None, "solver": "CVXOPT",
           "iterations": 27, "solver_s": 13.5, "per_iteration_s": 0.5, "baseline_per_iteration_s": 200.0,
           "baseline_capped_iterations": 2, "baseline_capped_wall_s": 480.0, "baseline_solver_s": 400.0,
           "gamma": 0.73, "baseline_gamma": None}
    line = [x for x in scale.markdown([row]).splitlines() if x.startswith("| analysis wirtinger")][0]
    assert "400.0 an iteration (Clarabel capped at 2 it.)" in line and "capped: 480 for 2 it." in line
    assert scale._per_iteration(400.0, 2) == 200.0 and scale._per_iteration(None, 2) is None


# ------------------------------------------------------------------------------------------ the design at large n

def test_screen_batches_shrink_above_order_8():
    """Up to n = 8 the start screen keeps its fixed batches (the paper's plants see no change); above, the batches
    shrink with the n⁶ cost of a delay margin, never below 16 and 8 gains."""
    from jaxdelay.batched import BATCH, HINF_BATCH, batch_sizes

    assert all(batch_sizes(n) == (BATCH, HINF_BATCH) for n in (1, 2, 4, 8))
    sizes = [batch_sizes(n) for n in (9, 12, 16, 32)]
    assert sizes == sorted(sizes, reverse=True) and sizes[-1] == (16, 8) and sizes[0][0] < BATCH
    assert all(k % 8 == 0 and kh % 8 == 0 for k, kh in sizes)


def test_zero_delay_prefilter_matches_the_closed_loops():
    """The large-plant screen's pre-filter: A_c + A_h,c Hurwitz at every vertex, against jaxdelay.closed_loop one
    vertex and one gain at a time (NumPy eigenvalues); a non-finite gain is rejected."""
    from jaxdelay import closed_loop
    from jaxdelay.synthesis._start import _stable_at_zero

    s = plant(5)
    F = np.random.default_rng(0).normal(size=(40, 1, 2)) * 3
    F[3, 0, 0] = np.nan
    got = _stable_at_zero(s, F)
    ref = [bool(np.all(np.isfinite(G))) and all(
        np.linalg.eigvals(closed_loop(s.vertex(i), G).A + closed_loop(s.vertex(i), G).Ah).real.max() < 0
        for i in range(s.n_vertices)) for G in F]
    assert list(got) == ref and 0 < sum(ref) < len(ref)


def test_stall_test_projects_the_recent_rate_over_the_budget_left():
    """stalled(): the mean relative decrease of the last 5 steps times the steps left, against 0.25 %: a run falling
    by 1e-4 a step stalls with 10 steps left (0.1 % reachable) and not with 50 (0.5 %); a short run never does."""
    from jaxdelay.synthesis._default import STALL_RTOL, WINDOW, stalled

    hist = [1.0 * (1 - 1e-4) ** k for k in range(WINDOW + 2)]
    assert stalled(hist, 10) and not stalled(hist, 50)
    assert not stalled(hist[:WINDOW], 1)
    fast = [1.0 * (1 - 1e-2) ** k for k in range(WINDOW + 2)]
    assert not stalled(fast, 1) and STALL_RTOL == pytest.approx(2.5e-3)


def test_float_ranked_fixed_gain_is_a_proof_only_once_verified():
    """solve_fixed_gain(exact=False): the same SDP's point, float-checked only and marked so; verified_certificate
    hands it to the exact verifier (the reference), which accepts it at its γ or a hair above; a γ 10 % below the
    optimum fails both checks."""
    import dataclasses

    from jaxdelay.certificate import sof_controller
    from jaxdelay.lmi._certify import FLOAT_CHECKED
    from jaxdelay.lmi.analysis import solve_fixed_gain, verified_certificate
    from jaxdelay.verification import float_check, verify

    s = plant(3)
    ranked = solve_fixed_gain(s, s, F0, sof_controller(F0), 0.3, None, None, "corollary1", exact=False)
    exact = solve_fixed_gain(s, s, F0, sof_controller(F0), 0.3, None, None, "corollary1")
    c = ranked.cert
    assert c.extra["check"] == FLOAT_CHECKED and ranked.report is None and "check" not in exact.cert.extra
    assert float_check(s, c) and c.gamma == pytest.approx(exact.cert.gamma, rel=1e-6)
    v = verified_certificate(s, c)
    assert "check" not in v.extra and verify(s, v, interior_samples=0).certified
    assert c.gamma <= v.gamma <= c.gamma * (1 + 1e-3) and verified_certificate(s, v) is v
    low = dataclasses.replace(exact.cert, gamma=0.9 * exact.cert.gamma)
    assert not float_check(s, low) and not verify(s, low, interior_samples=0).certified


@pytest.mark.parametrize("kept", [False, True])
def test_design_with_float_ranked_starts_returns_a_verified_certificate(monkeypatch, kept):
    """Starts ranked by the float check (the rule lowered to order 1, so that Example 2 uses it): the design's
    certificate is the exact verifier's, also when a start itself is kept (the end point's analysis taken away)."""
    from jaxdelay import load_system
    from jaxdelay.synthesis import _probes, _warm, design
    from jaxdelay.verification import verify

    monkeypatch.setattr(_warm, "RANK_BY_FLOAT_FROM_N", 1)
    if kept:
        monkeypatch.setattr(_probes, "_finish", lambda *a: (None, None))
    s = load_system("paper:2")
    r = design(s, 0.5, max_iter=2, starts=2)
    assert r.certified and "check" not in r.certificate.extra
    assert verify(s, r.certificate, interior_samples=0).certified


def test_large_plant_skips_probing_starts_far_above_the_best(monkeypatch):
    """From order 9 a start more than PROBE_RTOL above the best probe's γ gets no probe steps; below order 9 every
    start is probed (the paper's plants see no change)."""
    import types

    from jaxdelay.synthesis import _probes
    from jaxdelay.synthesis._options import DescentOptions
    from jaxdelay.types import SolveCount

    probed = []

    def descend(plant, F, vals, h_max, d, opts, info):   # a probe that moves nothing
        probed.append(float(F[0, 0]))
        info["stop"] = "budget"
        return F, vals, [], [], SolveCount()

    monkeypatch.setattr(_probes, "descend", descend)
    start = lambda g: (types.SimpleNamespace(gamma=g, gain=lambda: np.full((1, 1), g),
                                             point=types.SimpleNamespace(values=lambda: {"gamma2": g * g})), "screen")
    gammas = (1.0, 1.0 + _probes.PROBE_RTOL / 2, 1.0 + 2 * _probes.PROBE_RTOL)
    for n, want in ((_probes.PROBE_FROM_N, gammas[:2]), (_probes.PROBE_FROM_N - 1, gammas)):
        probed.clear()
        out = {"solves": SolveCount(), "iterations": 0, "log": []}
        best = _probes._probe_starts(types.SimpleNamespace(n=n), [start(g) for g in gammas], 0.3, None, 12,
                                     DescentOptions(), out)
        assert probed == pytest.approx(list(want)) and best["idx"] == 0


@pytest.mark.parametrize("condition, d", [(None, None), (None, 0.5), ("wirtinger", None), ("bessel-legendre-2", 0.3)])
def test_data_by_unknown_equals_the_full_stack(condition, d):
    """FixedGainData evaluates the builder one LK matrix at a time; the blocks are, bit for bit, those of one
    evaluation on the full stack of unit points (every matrix stacked at once), and its rows are those data."""
    from jaxdelay.lmi._builders import EPS
    from jaxdelay.lmi._conic import STACKED, psd_rows

    s = plant(3)
    cond = get_condition(condition, dof=False, d=d)
    fg = FixedGainData(s, cond, EPS)
    F = np.array([[0.3, -0.2]])
    coef = cond.coefficients(0.3, d, NUMPY)
    blocks = lambda lk, g2, ops: [(-1.0, M) for i in range(s.n_vertices)
                                  for _, M in cond.negative(s.vertex(i), F, lk, coef, g2, ops=ops)]
    got, ref = fg._by_unknown(blocks), blocks(fg.lk, fg.g2, STACKED)
    assert len(got) == len(ref) and all(np.array_equal(a, np.asarray(b)) for (_, a), (_, b) in zip(got, ref))
    data = fg.data(F, coef)
    first = psd_rows(np.asarray(ref[0][1]), -1.0, EPS)[0]
    npos = sum(k * (k + 1) // 2 for _, M in cond.positive(fg.lk, STACKED) for k in [np.shape(M)[-1]])
    assert np.array_equal(data.A.toarray()[npos:npos + len(first)], first)
