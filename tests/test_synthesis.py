"""Synthesis: the descent's algebra, Algorithm 1's steps, monotone γ, DOF ≥ SOF, verified results.

References are independent computations: the remainder identity is checked against omega()
itself at random points; certificates against the exact verifier; the certified γ against the
constant-delay H∞ norm of the frozen vertex loops (jaxdelay.hinf_norm, a lower bound).
"""
import numpy as np
import pytest

from jaxdelay import augment, closed_loop, hinf_norm, load_system
from jaxdelay.errors import InputError
from jaxdelay.lmi.conditions import NUMPY, omega
from jaxdelay.synthesis import design, design_max_h
from jaxdelay.synthesis._steps import remainder_factors
from jaxdelay.verification import verify


@pytest.fixture(scope="module")
def ex2():
    return load_system("paper:2")


def _rand_spd(rng, n):
    M = rng.standard_normal((n, n))
    return M @ M.T + n * np.eye(n)


@pytest.mark.parametrize("spec,rate", [("paper:1", True), ("paper:3", False)])
def test_remainder_identity_matches_omega(spec, rate):
    """Ω(X,F) = Ω(X,F₀) + Ω(X₀,F) − Ω(X₀,F₀) + a'b + b'a: the linearisation and its remainder
    (what the convex overbound bounds) reproduce omega() exactly, to 1e-10 relative."""
    s = load_system(spec)
    rng = np.random.default_rng(1)
    n, q, r = s.n, s.q, s.r
    X = [_rand_spd(rng, n) for _ in range(4)]
    X0 = [_rand_spd(rng, n) for _ in range(4)]
    F, F0 = rng.standard_normal((s.m, s.p)), rng.standard_normal((s.m, s.p))
    h, g2, d = 0.7, 2.3, (0.4 if rate else None)
    for i in range(s.n_vertices):
        v = s.vertex(i)
        P, Q, R, S = X
        P0, Q0, R0, S0 = X0
        Qx, Q0x = (Q, Q0) if rate else (None, None)
        full = omega(v, F, P, Qx, R, S, h, g2, d, ops=NUMPY)
        lin = (omega(v, F0, P, Qx, R, S, h, g2, d, ops=NUMPY) + omega(v, F, P0, Q0x, R0, S0, h, g2, d, ops=NUMPY)
               - omega(v, F0, P0, Q0x, R0, S0, h, g2, d, ops=NUMPY))
        a, b = remainder_factors(v, P - P0, S - S0, F - F0, n, q, r)
        rem = a.T @ b + b.T @ a
        assert np.allclose(full, lin + rem, rtol=1e-10, atol=1e-10 * np.abs(full).max())
        # and the overbound dominates the remainder for any τ > 0
        for tau in (0.1, 1.0, 10.0):
            gap = tau * a.T @ a + b.T @ b / tau - rem
            assert np.linalg.eigvalsh(0.5 * (gap + gap.T))[0] >= -1e-9 * np.abs(gap).max()


def _vertex_hinf(system, F, h):
    """max over vertices of the constant-delay H∞ norm of the frozen loop (independent lower bound)."""
    out = 0.0
    for i in range(system.n_vertices):
        cl = closed_loop(system.vertex(i), F)
        out = max(out, float(hinf_norm(cl.A, cl.Ah, cl.B, cl.C, cl.D, h)))
    return out


@pytest.fixture(scope="module")
def sof2(ex2):
    return design(ex2, 0.3, None, max_iter=20, starts=2)


def test_default_sof_certified_monotone_and_above_hinf(ex2, sof2):
    r = sof2
    assert r.certified and r.status == "certified" and r.method == "default"
    rep = verify(ex2, r.certificate)
    assert rep.certified, rep.reasons
    assert r.certificate.gamma == pytest.approx(r.gamma)
    hist = np.array(r.gamma_history)
    assert len(hist) >= 2 and np.all(np.diff(hist) <= 1e-12 * hist[:-1])  # never rises
    assert r.gamma <= hist[0] * (1 + 1e-9)
    F = r.certificate.gain()
    for h in (0.0, 0.15, 0.3):
        assert _vertex_hinf(ex2, F, h) <= r.gamma * (1 + 1e-6)
    # the paper's Example 2 SOF claim is γ = 2.09 at h_max = 0.51; at 0.3 we must do at least as well
    assert r.gamma < 2.09


def test_dof_never_worse_than_its_sof(ex2, sof2):
    r = design(ex2, 0.3, None, controller="dof", nc=1, max_iter=6, warm_start=sof2, starts=1, dynamics=False)
    assert r.certified
    assert verify(ex2, r.certificate).certified
    assert r.certificate.is_dof and r.controller["nc"] == 1
    assert r.gamma <= r.extra["sof_gamma"] * (1 + 1e-9)
    assert r.collapsed_to_sof in (True, False)
    # the designed DOF loop's constant-delay H∞ norm never exceeds its certificate
    plant = augment(ex2, 1)
    F = r.certificate.gain()
    for h in (0.0, 0.3):
        assert _vertex_hinf(plant, F, h) <= r.gamma * (1 + 1e-6)


def test_gamma_target_and_gain_bound(ex2, sof2):
    target = sof2.gamma * 1.05
    r = design(ex2, 0.3, None, gamma=target, warm_start=sof2)
    assert r.certified and r.gamma <= target and verify(ex2, r.certificate).certified
    # a gain bound is respected by the result (spectral form F'F < αI)
    alpha = 4.0
    rb = design(ex2, 0.3, None, gain_bound=alpha, max_iter=6, starts=1)
    if rb.certified:
        assert np.linalg.norm(rb.certificate.gain(), 2) ** 2 < alpha
        assert verify(ex2, rb.certificate).certified


def test_design_max_h(ex2, sof2):
    g = sof2.gamma * 1.02
    r = design_max_h(ex2, g, None, h_start=0.3, rtol=0.05, warm_start=sof2, max_iter=6, starts=1)
    assert r.certified and r.h_max >= 0.3 and r.gamma <= g
    assert verify(ex2, r.certificate).certified
    assert r.certificate.h_max == pytest.approx(r.h_max)


def test_paper_algorithm1_small_case(ex2):
    """Algorithm 1 at a loose γ: k = 1 starts from F₀ = 0 and λ₀ = 10⁴; λ_k is finite every round; it
    stops at the first k with λ_k ≤ −λ* = 0 (all earlier λ > 0); the result verifies; the gain bound holds."""
    alpha = 1e4
    for kind in ("spectral", "trace"):
        r = design(ex2, 0.2, None, gamma=4.0, method="paper", max_iter=200, gain_bound=alpha, gain_bound_kind=kind)
        assert r.method == "paper"
        lams = [e["lambda"] for e in r.log]
        assert r.certified, r.reasons
        assert lams[-1] <= 0 and all(l > 0 for l in lams[:-1])
        assert r.iterations == len(lams) == r.log[-1]["k"]
        assert verify(ex2, r.certificate).certified and r.gamma == pytest.approx(4.0)
        F = r.certificate.gain()
        bound = np.linalg.norm(F, 2) ** 2 if kind == "spectral" else np.sum(F * F)
        assert bound < alpha * (1 + 1e-6)
    # a γ below the feedthrough lower bound (D_zw = [1, 1]': ‖D‖ = √2) cannot be reached
    bad = design(ex2, 0.2, None, gamma=1.0, method="paper", max_iter=15)
    assert not bad.certified and bad.reasons


def test_paper_step_k1_uses_F0_zero_lambda0():
    """Step 2 at k = 1 is Σ(F₀ = 0, λ₀ = 10⁴): with the huge shift it is feasible even for an unstable
    open loop, and Step 3 then returns λ₁ far below λ₀."""
    from jaxdelay.synthesis._paper import LAMBDA0, Algorithm1Options, algorithm1
    s = load_system("paper:3")  # open loop not asymptotically stable
    cert, log, k, reason = algorithm1(s, s, False, 0.5, None, 3.0, Algorithm1Options(k_max=1))
    assert log[0]["k"] == 1 and log[0]["step2"] == "optimal"
    assert log[0]["lambda"] < LAMBDA0 / 2


def test_input_errors(ex2):
    with pytest.raises(InputError):
        design(ex2, -1.0)
    with pytest.raises(InputError):
        design(ex2, 0.3, controller="dof", nc=0)  # nc=None means n (tests/test_design_options.py)
    with pytest.raises(InputError):
        design(ex2, 0.3, gain_bound_kind="frobenius")
    with pytest.raises(InputError):
        design(ex2, 0.3, method="magic")


def test_bench_section_registered():
    import benchmarks as bench
    assert "synthesis" in bench.available_sections()
    mod = bench.load_section("synthesis")
    assert callable(mod.run) and mod.TITLE


def test_convergence_test_needs_window_and_stationarity():
    from jaxdelay.synthesis._default import RTOL_STEP, RTOL_WINDOW, WINDOW, converged
    flat = [1.0] * (WINDOW + 1)
    assert converged(flat)[0]
    # slow but steady: each step below the window threshold in sum? no: 0.01 % per step over 5 steps
    steady = [1.0 * (1 - 1e-4) ** k for k in range(WINDOW + 1)]
    ok, win, last = converged(steady)
    assert not ok and win == pytest.approx((steady[0] - steady[-1]) / steady[-1])
    # a window that barely moves but whose last step is large is not converged either
    jump = [1.0] * WINDOW + [1.0 - 0.5 * RTOL_WINDOW]
    ok, win, last = converged(jump)
    assert last > RTOL_STEP and not ok
    assert not converged([1.0, 1.0])[0]                # too short to judge


def test_stall_text_names_the_stall_not_the_convergence_thresholds():
    from jaxdelay.synthesis._default import WINDOW
    from jaxdelay.synthesis._probes import _convergence
    stalled = _convergence({"stop": "converged", "stalled": 0.03, "window_change": 0.0288, "last_step": 0.0047},
                           22, 60, None, 0.19)
    assert stalled["text"].startswith("stalled") and "3 %" in stalled["text"] and f"last {WINDOW}" in stalled["text"]
    plain = _convergence({"stop": "converged", "window_change": 1e-5, "last_step": 1e-6}, 22, 60, None, 0.19)
    assert plain["text"].startswith("converged") and "stall" not in plain["text"]


def test_design_reports_convergence_and_agrees_with_analyze(ex2, sof2):
    """The reported γ is the smallest certified for the final gain: a fixed-gain analysis of that
    gain (analyze, as the CLI runs it) gives exactly the γ the design recorded for it, and no less
    than the design's γ."""
    from jaxdelay.lmi.analysis import analyze
    conv = sof2.convergence
    assert conv["stop"] in ("converged", "budget", "rejected") and conv["text"]
    if conv["stop"] == "budget":
        assert "stopped at budget" in conv["text"] and "still improving by" in conv["text"]
    a = analyze(ex2, sof2.certificate.gain(), 0.3)
    assert a.certified and a.gamma == pytest.approx(conv["gamma_analysis"], rel=1e-12)
    assert sof2.gamma <= a.gamma * (1 + 1e-12)
    assert sof2.to_dict()["convergence"]["text"] == conv["text"]


def test_uncontrollable_unstable_plant_is_an_infeasible_start():
    """ẋ = 0.5x + w with B_u = 0: no gain stabilises it (the loop's pole is 0.5 for every F), so no
    start certifies and the default method says so, with or without the continuation in h_max."""
    from jaxdelay._system import make_system

    s = make_system(A=[[0.5]], Ah=[[0.0]], Bw=[[1.0]], Bu=[[0.0]], Cz=[[1.0]], Cy=[[1.0]])
    for explore, why in ((True, "even by continuation"), (False, "at this h_max")):
        r = design(s, 0.2, explore=explore)
        assert not r.certified and r.status == "infeasible_start" and r.certificate is None
        assert r.reasons[0].endswith(why) if not explore else why in r.reasons[0]


@pytest.mark.parametrize("kw", [dict(max_iter=6, starts=2), dict(controller="dof", nc=1, max_iter=4, starts=1, dynamics=False),
                                dict(condition="wirtinger", max_iter=2, starts=1), dict(method="paper", gamma=4.0, max_iter=40)],
                         ids=["sof", "dof", "wirtinger", "paper"])
def _count_sdps(monkeypatch):
    """Count every SDP a design solves, at the two doors they go through: lmi._solvers.solve (cvxpy
    problems) and lmi._solvers.solve_data (the descent's steps as conic data; its fallback to the rest
    of the chain goes through solve again and is one SDP, not two). Returns the counter dict."""
    from jaxdelay.lmi import _solvers
    calls = {"sdp": 0, "attempts": 0, "inside": False}
    real, real_data = _solvers.solve, _solvers.solve_data

    def counting(problem, *a, **k):
        status, attempts = real(problem, *a, **k)
        if not calls["inside"]:
            calls["sdp"] += 1
            calls["attempts"] += len(attempts)
        return status, attempts

    def counting_data(*a, **k):
        calls["inside"] = True
        try:
            status, attempts, x = real_data(*a, **k)
        finally:
            calls["inside"] = False
        calls["sdp"] += 1
        calls["attempts"] += len(attempts)
        return status, attempts, x

    monkeypatch.setattr(_solvers, "solve", counting)
    monkeypatch.setattr(_solvers, "solve_data", counting_data)
    return calls


@pytest.mark.parametrize("kw", [dict(max_iter=6, starts=2), dict(controller="dof", nc=1, max_iter=4, starts=1, dynamics=False),
                                dict(condition="wirtinger", max_iter=2, starts=1), dict(method="paper", gamma=4.0, max_iter=40)],
                         ids=["sof", "dof", "wirtinger", "paper"])
def test_reported_sdp_solves_are_the_solves_made(ex2, monkeypatch, kw):
    """sdp_solves is the number of SDPs the design really solved, counted here independently (the
    starts, ray search, descent, polish and, for DOF, the SOF stage; for a non-paper condition also its
    paper-condition start)."""
    calls = _count_sdps(monkeypatch)
    r = design(ex2, 0.3, **kw)
    assert r.certified, r.reasons
    assert calls["sdp"] > 0 and r.sdp_solves == calls["sdp"] and r.solves.calls == calls["attempts"]
    assert r.to_dict()["sdp_solves"] == calls["sdp"]


def test_design_max_h_sums_the_solves_of_its_designs(ex2, monkeypatch):
    calls = _count_sdps(monkeypatch)
    r = design_max_h(ex2, 2.5, None, h_start=0.3, rtol=0.2, max_iter=3, starts=1)
    assert r.certified and r.sdp_solves == calls["sdp"] > 0


def _reference_step(plant, F0, P0, S0, h_max, d, tau, cap, bound_kind, alpha, decay):
    """The descent's step SDP written in cvxpy from omega_hat on cvxpy expressions (the formulation the
    step had before it was written straight into conic data): an independent second statement."""
    import cvxpy as cp
    from jaxdelay.lmi.analysis import CVX_OPS, lmi_le, positive_definite, sym_var
    from jaxdelay.lmi.conditions import omega_hat
    from jaxdelay.synthesis._steps import _gain_part

    n, m, p, q, r = plant.n, plant.m, plant.p, plant.q, plant.r
    F = cp.Variable((m, p))
    P, R, S = sym_var(n, "P"), sym_var(n, "R"), sym_var(n, "S")
    Q = sym_var(n, "Q") if d is not None else None
    g2 = cp.Variable(nonneg=True)
    cons = positive_definite(1e-7, P, R, S, Q) + [g2 <= cap]
    for i in range(plant.n_vertices):
        v = plant.vertex(i)
        lin = (omega_hat(v, F0, P, Q, R, S, 1 / h_max ** 2, g2, None if d is None else 1 - d, shift=decay, ops=CVX_OPS)
               + _gain_part(v, F, P0, S0, decay, CVX_OPS) - _gain_part(v, F0, P0, S0, decay, NUMPY))
        a, b = remainder_factors(v, P - P0, S - S0, F - F0, n, q, r)
        M = cp.bmat([[lin, a.T, b.T], [a, -np.eye(m) / tau, np.zeros((m, m))], [b, np.zeros((m, m)), -tau * np.eye(m)]])
        cons.append(lmi_le(M, 1e-7))
    if bound_kind == "spectral":
        cons.append(cp.bmat([[-alpha * np.eye(p), F.T], [F, -np.eye(m)]]) << 0)
    elif bound_kind == "trace":
        cons.append(cp.sum_squares(F) <= alpha)
    prob = cp.Problem(cp.Minimize(g2), cons)
    prob.solve(solver="CLARABEL")
    return prob.status, g2.value


@pytest.mark.parametrize("spec,rate,bound_kind,decay,gain", [("paper:2", False, None, None, None),
                                                             ("paper:3", True, "spectral", 0.1, [[-0.3704, -1.2470]]),
                                                             ("own:1", False, "trace", None, [[10.0]])])
def test_step_conic_data_matches_cvxpy_statement(spec, rate, bound_kind, decay, gain):
    """The step's conic data (Clarabel directly) and the same SDP stated in cvxpy reach the same optimal
    γ² to 1e-6 relative, at a certified design point (so the step is feasible), and the cvxpy problem the
    step builds for the chain after Clarabel fails solves to the same value too. (Not
    Example 1: with gains of order 10⁴ the three statements agree only to about 1e-3 in plant
    coordinates, the solver's accuracy there.) The point is put in the balanced coordinates in which the
    descent solves its steps."""
    from jaxdelay.synthesis._steps import LinearizedStep

    s = load_system(spec)
    d = 0.3 if rate else None
    h = 0.3
    from jaxdelay.lmi.analysis import analyze
    # a certified point: of a short design, or of the fixed-gain analysis of a moderate gain (at the
    # high gains designs reach on own:1, F ≈ 2·10³, the solvers agree only to about 1e-5)
    res = design(s, h, d, max_iter=2, starts=1) if gain is None else analyze(s, np.array(gain, float), h, d)
    assert res.certified
    pt = res.certificate.point.values()
    F0 = res.certificate.gain()
    # in the coordinates the descent solves in (P̃ = I)
    from jaxdelay.lmi.analysis import balancing_transform, transform_system
    T = balancing_transform(pt["P"])
    s = transform_system(s, T)
    pt = dict(pt, P=T.T @ pt["P"] @ T, S=T.T @ pt["S"] @ T)
    cap, tau = pt["gamma2"] * 1.5, 1.0
    alpha = 4.0 * max(np.linalg.norm(F0, 2) ** 2, 1.0) if bound_kind == "spectral" else 4.0 * max(np.sum(F0 ** 2), 1.0)
    step = LinearizedStep(s, rate, bound_kind)
    step.set(s, F0, pt["P"], pt["S"], h, d, tau, gamma2_cap=cap, alpha=alpha, decay=decay)
    status, attempts = step.solve(["CLARABEL"])
    ref_status, ref = _reference_step(s, F0, pt["P"], pt["S"], h, d, tau, cap, bound_kind, alpha, decay)
    assert status == "optimal" and ref_status == "optimal"
    assert attempts[0].solver == "CLARABEL"
    assert step.values()["gamma2"] == pytest.approx(ref, rel=1e-6)
    prob, read = step._cvxpy_statement()  # what the chain gets when Clarabel fails on the data
    prob.solve(solver="CLARABEL")
    assert prob.status == "optimal" and prob.value == pytest.approx(ref, rel=1e-6)
    assert read()["gamma2"] == pytest.approx(ref, rel=1e-6)
