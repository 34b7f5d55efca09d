"""Norm-optimal fixed-order controllers (jaxdelay.synthesis._norm_design) and their certification.

The plant ẍ = 0.05·ẋ(t − h) + u + w with y = x (position only) has no stabilising static gain for
small delays (s² − 0.05·s·e^{−sh} − k has negative damping; checked below on a grid of k and h), so
every static γ is infinite there, while the full-order (nc = 2) observer-based start stabilises it (nc = 1 finds no stable start yet).
"""
import math

import numpy as np
import pytest

from jaxdelay import Controller, analyze, make_system, spectral_abscissa
from jaxdelay.synthesis._norm_design import (_best_settled, balance_controller, bfgs_max, certify_controller,
                                             hinf_delay_free, min_norm_convex, norm_design)

H_MAX = 0.1


@pytest.fixture(scope="module")
def unobservable_rate():
    return make_system(A=[[0.0, 1.0], [0.0, 0.0]], Ah=[[0.0, 0.0], [0.0, 0.05]], Bu=[[0.0], [1.0]], Bw=[[0.0], [1.0]],
                       Cy=[[1.0, 0.0]], Cz=[[1.0, 0.0], [0.0, 0.0]], Du=[[0.0], [0.1]], name="no static gain")


def test_lazy_probe_checks_keep_what_checking_every_probe_kept():
    """The probes' stability checks run only on candidates (_best_settled): on random probes, some of whose checks
    raise f (or make it inf), the kept probes and their order are those of checking all and sorting (ties by
    index), each probe is checked at most once, and where every probe is stable only the kept ones are checked."""
    rng = np.random.default_rng(7)
    for trial in range(300):
        k = int(rng.integers(1, 9))
        f = rng.choice([0.5, 1.0, 1.5, 2.0], size=k) if trial % 3 == 0 else rng.uniform(0.0, 3.0, size=k)
        f[rng.random(k) < 0.1] = math.inf
        raised = np.where(rng.random(k) < 0.4, f + rng.choice([0.0, 0.25, 1.0, math.inf], size=k), f)
        calls = []

        def settle(i):
            calls.append(i)
            return f"x{i}'", float(raised[i]), None

        probes = [[f"o{i}", 0.0, f"x{i}", float(f[i]), (lambda i=i: settle(i)) if rng.random() < 0.8 else None]
                  for i in range(k)]
        settled_now = [p[4] is None for p in probes]
        eager = [(float(f[i]) if settled_now[i] else float(raised[i]), i) for i in range(k)]
        want = [i for v, i in sorted(eager) if math.isfinite(v)][:2]
        got = _best_settled(probes, 2)
        assert got == want
        for i in got:   # the kept probes carry their checked values
            assert probes[i][3] == eager[i][0] and probes[i][4] is None
        assert len(calls) == len(set(calls)) <= k   # each probe checked at most once
        if np.array_equal(raised, f):   # no check raises anything: only the probes kept were checked
            assert set(calls) <= set(got)


def test_min_norm_convex_of_two_unit_vectors():
    g = min_norm_convex(np.array([[1.0, 0.0], [0.0, 1.0]]))
    np.testing.assert_allclose(g, [0.5, 0.5], atol=1e-6)
    # a point of the hull on the far side of the origin: the origin itself
    np.testing.assert_allclose(min_norm_convex(np.array([[1.0, 1.0], [-1.0, -1.0]])), [0.0, 0.0], atol=1e-6)


def test_bfgs_max_minimises_a_nonsmooth_max():
    # f(x) = max(|x1 − 1|, 2|x2 + 3|) has its minimum 0 at (1, −3), a kink in every direction
    def fun(x):
        a, b = abs(x[0] - 1), 2 * abs(x[1] + 3)
        g = np.array([np.sign(x[0] - 1), 0.0]) if a >= b else np.array([0.0, 2 * np.sign(x[1] + 3)])
        return max(a, b), g

    def bundle(x, delta):
        a, b = abs(x[0] - 1), 2 * abs(x[1] + 3)
        f = max(a, b)
        rows = [np.array([np.sign(x[0] - 1), 0.0])] if a >= f - delta else []
        rows += [np.array([0.0, 2 * np.sign(x[1] + 3)])] if b >= f - delta else []
        return np.array(rows)

    x, f = bfgs_max(fun, np.array([4.0, 2.0]), bundle=bundle, max_iter=200)
    assert f < 1e-4
    np.testing.assert_allclose(x, [1.0, -3.0], atol=1e-4)


def _rosenbrock(x):
    f = (1 - x[0]) ** 2 + 100 * (x[1] - x[0] ** 2) ** 2
    return f, np.array([-2 * (1 - x[0]) - 400 * x[0] * (x[1] - x[0] ** 2), 200 * (x[1] - x[0] ** 2)])


@pytest.mark.parametrize("limit", [0.3, 0.9, 2.0])
def test_bfgs_max_sparse_stability_checks_end_where_every_check_would(limit):
    # the stability check, asked every k accepted points, ends the run at the point before the first rejected one,
    # as a check at every point does; from (−1.2, 1) BFGS crosses x₁ = 0.3 and 0.9 on the way to (1, 1)
    ends = {}
    for k in (1, 3, 10):
        calls = []
        stable = lambda x: calls.append(1) is None and x[0] < limit
        x, f = bfgs_max(_rosenbrock, np.array([-1.2, 1.0]), stable=stable, check_every=k, max_iter=200, restarts=0)
        ends[k] = (x, f, len(calls))
    for k in (3, 10):
        np.testing.assert_array_equal(ends[k][0], ends[1][0])
    assert ends[1][0][0] < limit and ends[10][2] < ends[1][2]
    if limit > 1:
        np.testing.assert_allclose(ends[1][0], [1.0, 1.0], atol=1e-4)


def _dense_peak(A, B, C, D, w):
    G = C @ np.linalg.solve(1j * w[:, None, None] * np.eye(A.shape[0]) - A, B) + D
    s = np.linalg.svd(G, compute_uv=False)[:, 0]
    return s.max(), w[np.argmax(s)]


def test_hinf_delay_free_against_a_dense_frequency_grid():
    rng = np.random.default_rng(3)
    w = np.concatenate([[0.0], np.logspace(-3, 3, 30001)])
    for _ in range(20):
        n, q, r = rng.integers(2, 7), rng.integers(1, 4), rng.integers(1, 4)
        A = rng.standard_normal((n, n))
        A -= (np.linalg.eigvals(A).real.max() + rng.uniform(0.05, 1.0)) * np.eye(n)
        B, C, D = rng.standard_normal((n, q)), rng.standard_normal((r, n)), 0.3 * rng.standard_normal((r, q))
        g, wp = hinf_delay_free(A, B, C, D)
        ref, _ = _dense_peak(A, B, C, D, w)
        # σ_max at a frequency (never above the norm) and at least the dense grid's peak
        assert ref * (1 - 1e-9) <= g <= ref * (1 + 1e-3)
        assert g == pytest.approx(_dense_peak(A, B, C, D, np.array([wp]))[0], rel=1e-12)
    # a lightly damped resonance, ζ = 1e-3, ω = 5: 1/(s² + 2ζωs + ω²) peaks at ω√(1 − 2ζ²), 1/(2ζω²√(1 − ζ²))
    A = np.array([[0.0, 1.0], [-25.0, -0.01]])
    g, wp = hinf_delay_free(A, np.array([[0.0], [1.0]]), np.array([[1.0, 0.0]]), np.zeros((1, 1)))
    assert g == pytest.approx(1 / (2e-3 * 25 * np.sqrt(1 - 1e-6)), rel=1e-8)
    assert wp == pytest.approx(5 * np.sqrt(1 - 2e-6), rel=1e-6)
    assert hinf_delay_free(-A, np.ones((2, 1)), np.ones((1, 2)), np.zeros((1, 1)))[0] == math.inf
    # overflow (a line search's far trial point) reads as unstable, never as a small value
    huge = np.array([[-1e300, 1e300], [0.0, -1.0]])
    assert hinf_delay_free(huge, np.full((2, 1), 1e300), np.full((1, 2), 1e300), np.zeros((1, 1)))[0] == math.inf


def test_balancing_keeps_the_transfer_function():
    rng = np.random.default_rng(0)
    Ac = -np.diag([1.0, 3.0, 10.0]) + 0.3 * rng.standard_normal((3, 3))
    Bc, Cc, Dc = rng.standard_normal((3, 2)), rng.standard_normal((1, 3)), rng.standard_normal((1, 2))
    T = np.diag([1e3, 1.0, 1e-3])
    bad = Controller.dof(np.linalg.inv(T) @ Ac @ T, np.linalg.inv(T) @ Bc, Cc @ T, Dc)
    good, _ = balance_controller(bad)
    for w in (0.0, 0.7, 5.0):
        G = lambda k: k.Cc @ np.linalg.solve(1j * w * np.eye(3) - k.Ac, k.Bc) + k.Dc
        np.testing.assert_allclose(G(good), G(bad), rtol=1e-9, atol=1e-12)
    assert np.abs(good.Fbar).max() < 1e-2 * np.abs(bad.Fbar).max()


def test_no_static_gain_stabilises_the_plant(unobservable_rate):
    ks = np.linspace(-30.0, 30.0, 61)
    A = np.array(unobservable_rate.A[0]) + np.array(unobservable_rate.Bu[0]) @ ks[:, None, None] @ np.array(unobservable_rate.Cy[0])
    for h in (0.0, 0.5 * H_MAX, H_MAX):
        a = np.asarray(spectral_abscissa(A, np.broadcast_to(unobservable_rate.Ah[0], A.shape), h))
        assert np.all(a > 0.0), h


@pytest.mark.slow  # ~20 s with JAX's compile cache, ~2 min without (a fresh 4-state compile)
def test_norm_design_then_certification(unobservable_rate):
    r = norm_design(unobservable_rate, H_MAX, 2, static_gains=[np.array([[-1.0]])], max_iter=40)
    assert r.stable and math.isfinite(r.norm) and r.controller.nc == 2 and not r.controller.collapsed()
    cert, ctrl, solves, why = certify_controller(unobservable_rate, r.controller, H_MAX, None, "corollary2")
    assert cert is not None, why
    # the frozen-loop norm bounds any certificate from below (both computed independently)
    assert cert.gamma >= r.norm * (1 - 1e-6)
    # the certificate is of the balanced realisation; the analysis of that controller agrees
    a = analyze(unobservable_rate, ctrl, H_MAX)
    assert a.certified and a.gamma <= cert.gamma * 1.05


@pytest.mark.slow  # the norm design's compile, as above
def test_certify_survives_a_badly_scaled_controller(unobservable_rate):
    r = norm_design(unobservable_rate, H_MAX, 2, static_gains=[np.array([[-1.0]])], max_iter=40)
    k = r.controller
    t = 1e4  # x_c → t·x_c: B_c/t, C_c·t
    bad = Controller.dof(k.Ac, k.Bc / t, k.Cc * t, k.Dc)
    c1, *_ = certify_controller(unobservable_rate, k, H_MAX, None, "corollary2")
    c2, *_ = certify_controller(unobservable_rate, bad, H_MAX, None, "corollary2")
    assert c1 is not None and c2 is not None
    assert abs(c2.gamma - c1.gamma) <= 1e-3 * c1.gamma


@pytest.mark.slow
def test_dof_design_beats_every_static_gain(unobservable_rate):
    from jaxdelay import design

    # independent scan of static gains: none is certified (none stabilises)
    static = [analyze(unobservable_rate, [[k]], H_MAX) for k in np.linspace(-20.0, 20.0, 21)]
    assert not any(a.certified for a in static)
    r = design(unobservable_rate, H_MAX, None, controller="dof", nc=2, max_iter=8, starts=1, dynamics=True)
    assert r.certified and math.isfinite(r.gamma)
    assert r.collapsed_to_sof is False and r.controller["nc"] == 2
    assert "dynamics_started_gamma" in r.extra and "sof_started_gamma" in r.extra


@pytest.mark.slow  # about 10 minutes on 2 loaded cores: the norm design of a 4th-order controller, then DOF designs
def test_example3_dof4_by_continuation_in_h_beats_the_static_gains():
    """Example 3, Corollary 2, h_max = 0.5, n_c = 4 (issues 10, 29): the dynamics-started design ends certified
    at 0.5 below 1.0, not collapsed (directly, or by the continuation in h_max, which then ends at 0.5).
    References: the exact verifier; the SOF-started design's γ of the same run (static gains: 2.32); and
    the constant-delay H∞ norm of the final loop at delays in [0, 0.5], a lower bound the certified γ
    cannot undercut."""
    from jaxdelay import closed_loop, design, hinf_norm, load_system
    from jaxdelay.verification import verify

    s = load_system("paper:3")
    r = design(s, 0.5, None, controller="dof", nc=4, dynamics=True)
    assert r.certified and r.collapsed_to_sof is False and r.controller["nc"] == 4
    assert verify(s, r.certificate).certified
    assert r.gamma < 1.0 and r.gamma < r.extra["sof_started_gamma"] * 0.5
    if r.extra.get("h_continuation"):
        assert r.extra["h_continuation"][-1][0] == 0.5
    pl, F = r.certificate.plant(s), r.certificate.gain()
    lb = max(float(hinf_norm(*closed_loop(pl.vertex(i), F), h)) for i in range(pl.n_vertices)
             for h in np.linspace(0.0, 0.5, 6))
    assert lb <= r.gamma * (1 + 1e-6)


def test_shipped_example3_dynamic_controller_certificate():
    """The certificate `jaxdelay design paper:3 --hmax 0.5 --controller dof --nc 4 --dynamics` produced
    (shipped in data/certificates): the exact verifier accepts it, the controller is dynamic (B_c, C_c
    ≠ 0), and its γ is below 1.0 and not below the constant-delay H∞ norm of its own loop (an
    independent lower bound) at delays in [0, 0.5]."""
    from pathlib import Path
    from jaxdelay import closed_loop, hinf_norm, load_system
    from jaxdelay.certificate import load_certificate
    from jaxdelay.verification import verify

    s = load_system("paper:3")
    c = load_certificate(Path(__file__).resolve().parents[1] / "jaxdelay" / "data" / "certificates" / "paper3_dof4_dynamic.json")
    assert c.condition == "corollary2" and c.h_max == 0.5 and c.gamma < 1.0
    assert verify(s, c).certified
    ctl = c.controller
    assert np.asarray(ctl["Ac"]).shape == (4, 4) and np.abs(ctl["Bc"]).max() > 1 and np.abs(ctl["Cc"]).max() > 1
    pl, F = c.plant(s), c.gain()
    lb = max(float(hinf_norm(*closed_loop(pl.vertex(i), F), h)) for i in range(pl.n_vertices) for h in (0.0, 0.25, 0.5))
    assert 0.25 < lb <= c.gamma * (1 + 1e-6)


def test_objective_compiled_once_per_shape_and_each_plant_its_own(monkeypatch):
    # the jitted functions take the plant as an argument: a second plant of the same shape reuses the trace, and
    # each objective still measures its own plant (reference: the delay-free small-gain loops built without jit)
    from jaxdelay.synthesis import _norm_design as nd

    def plant(a):
        return make_system(A=[[0.0, 1.0], [-a, -1.0]], Ah=[[0.0, 0.0], [0.1, 0.0]], Bu=[[0.0], [1.0]],
                           Bw=[[0.0], [1.0]], Cy=[[1.0, 0.0]], Cz=[[1.0, 0.0], [0.0, 0.0]], Du=[[0.0], [0.1]])

    traced = []
    sg_loops = nd._sg_loops
    monkeypatch.setattr(nd, "_sg_loops", lambda *a: traced.append(1) or sg_loops(*a))  # counts the traces
    x = np.array([-0.5, 0.0, 0.0])  # F̄ = −0.5, log τ = 0
    vals = []
    for a in (1.0, 3.0):
        traced.clear()
        obj = nd._Objective(plant(a), 0.2, 1, 5, 0.0, robust=True)
        obj.gh = 0.4
        g, _ = obj._norms(x)
        first = len(traced)
        cl = sg_loops(plant(a), nd._grids(plant(a), 0.2, 1, 5), x, 0.4)
        ref = hinf_delay_free(*(np.asarray(M)[0] for M in cl))[0]
        assert g[0, 0] == pytest.approx(ref, rel=1e-9)
        vals.append(g[0, 0])
    assert first == 0  # the second plant, of the first one's shape: no new trace
    assert vals[0] != pytest.approx(vals[1], rel=1e-3)  # two plants, two values: no constant of the first kept


def test_small_gain_proved_reads_the_first_level():
    from jaxdelay.synthesis._norm_design import NormDesignResult

    def result(levels):
        return NormDesignResult(Controller.sof(np.zeros((1, 1))), 1.0, 0, 0.1, True, np.zeros(1), [], 0, 0.0, "x",
                                levels=levels)

    assert result([(2.0, 1.5), (1.5, 1.4)]).small_gain_proved
    assert not result([(2.0, 2.1)]).small_gain_proved  # above its level: the test proved nothing
    assert not result([(2.0, 1.9999)]).small_gain_proved  # within SMALL_GAIN_PROOF of it
    assert not result([]).small_gain_proved  # the constant-delay objective


def test_line_search_skips_the_gradient_where_the_decrease_fails():
    """A function with ``lazy`` gets the same BFGS run as without it, with fewer gradients evaluated."""
    calls = {"grad": 0}

    def value(x):
        return float(np.max(np.abs(x - [3.0, -1.0])) + 0.1 * x @ x)

    def fun(x):
        return value(x), _g(x)

    def _g(x):
        calls["grad"] += 1
        k = int(np.argmax(np.abs(x - [3.0, -1.0])))
        g = 0.2 * x
        g[k] += np.sign(x[k] - [3.0, -1.0][k])
        return g

    class Lazy:
        def __call__(self, x):
            return fun(x)

        def lazy(self, x):
            return value(x), lambda: _g(x)

    x1, f1 = bfgs_max(fun, np.array([10.0, 7.0]), max_iter=50)
    plain = calls["grad"]
    calls["grad"] = 0
    x2, f2 = bfgs_max(Lazy(), np.array([10.0, 7.0]), max_iter=50)
    np.testing.assert_array_equal(x1, x2)
    assert f1 == f2 and calls["grad"] < plain / 2
