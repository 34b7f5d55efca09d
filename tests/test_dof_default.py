"""Dynamic controllers in the everyday path (issue 29): a Dynamic structure runs the dynamics-started design
by default beside the SOF-started one, the better certified result wins, both γ are reported; the damping
floor of the norm design; the margin-SDP fallback of the controller certification.

References: the exact verifier (every certificate), the SOF design of the same run (the DOF result is
never above it: the SOF embedding is a candidate), and closed forms (the shifted characteristic
function, the H∞ norm of a first-order loop).
"""
import math

import numpy as np
import pytest

import jaxdelay as jd
from jaxdelay import make_system
from jaxdelay.errors import InputError
from jaxdelay.synthesis import _dof
from jaxdelay.synthesis._norm_design import NormDesignResult, _shifted, embed_static
from jaxdelay.types import Controller
from jaxdelay.verification import verify


def _generated(seed: int, n: int, p: int, vertices: int):
    """A plant as tools/make_own_plants.py draws them: open-loop unstable at every vertex (an eigenvalue
    of A at +0.3), small A_h, p of n states measured, z = (x₁, u)."""
    rng = np.random.default_rng(seed)
    lam = np.concatenate([[0.3], -0.5 - 2.0 * rng.random(n - 1)])
    V = rng.standard_normal((n, n)) + 2 * np.eye(n)
    A0 = V @ np.diag(lam) @ np.linalg.inv(V)
    verts = [dict(A=A0 + 0.05 * j * rng.standard_normal((n, n)), Ah=0.1 * rng.standard_normal((n, n)))
             for j in range(vertices)]
    s = make_system(vertices=verts, Bw=rng.standard_normal((n, 1)), Bu=rng.standard_normal((n, 1)),
                    Cz=np.vstack([np.eye(n)[:1], np.zeros((1, n))]), Du=[[0.0], [1.0]],
                    Cy=rng.standard_normal((p, n)), name=f"generated {seed}")
    assert all(np.linalg.eigvals(s.vertex(i).A).real.max() > 0 for i in range(vertices))  # open-loop unstable
    return s


def test_dynamic_structure_runs_the_dynamics_by_default(monkeypatch):
    """Descent() on a Dynamic structure calls the dynamics-started design; Descent(dynamics=False) does not;
    NormDesign does; a static structure refuses dynamics=True and never runs it."""
    calls = []

    def spy(system, plant, r, *args, **kw):
        calls.append(r.gamma)  # the candidate it runs against: the exact SOF embedding (it runs first)
        r.extra["dynamics_started_gamma"] = None
        return r

    monkeypatch.setattr(_dof, "_dynamics_started", spy)
    s = jd.load_system("paper:2")
    dyn = jd.Problem(s, jd.Dynamic(1), jd.DelayBounds(h_max=0.3))
    r = jd.design(dyn, method=jd.Descent(max_iter=4, starts=1))
    assert len(calls) == 1 and r.certified and "dynamics_started_gamma" in r.to_dict()
    assert calls[0] == r.extra["sof_gamma"] and r.extra["sof_started_gamma"] <= calls[0]
    jd.design(dyn, method=jd.Descent(max_iter=4, starts=1, dynamics=False))
    assert len(calls) == 1
    jd.design(dyn, method=jd.NormDesign(jd.Descent(max_iter=4, starts=1, dynamics=False)))
    assert len(calls) == 2
    st = jd.Problem(s, jd.Static(), jd.DelayBounds(h_max=0.3))
    with pytest.raises(InputError) as e:
        jd.design(st, method=jd.Descent(dynamics=True))
    assert e.value.field == "dynamics"
    jd.design(st, method=jd.Descent(max_iter=2, starts=1))
    assert len(calls) == 2


@pytest.mark.parametrize("skip", [True, False])
def test_sof_started_descent_skipped_only_below_the_threshold(monkeypatch, skip):
    """The SOF-started descent runs after the dynamics-started design unless that one certified γ at most
    SOF_STARTED_SKIP × the SOF's (here the dynamics-started result is the embedding itself, γ = the SOF's, and
    the threshold is put just above 1 or at 0.5): skipped, the SOF-started γ reported is the embedding's."""
    def dyn(system, plant, r, *args, **kw):
        r.extra["dynamics_started_gamma"] = r.gamma
        return r

    descents = []
    real = _dof._design_sof

    def sof_started(*args, **kw):
        descents.append(kw.get("start_cert"))
        return real(*args, **kw)

    monkeypatch.setattr(_dof, "_dynamics_started", dyn)
    monkeypatch.setattr(_dof, "_design_sof", sof_started)
    monkeypatch.setattr(_dof, "SOF_STARTED_SKIP", 1 + 1e-9 if skip else 0.5)
    s = jd.load_system("paper:2")
    r = jd.design(jd.Problem(s, jd.Dynamic(1), jd.DelayBounds(h_max=0.3)), method=jd.Descent(max_iter=4, starts=1))
    assert r.certified and verify(s, r.certificate).certified and r.gamma <= r.extra["sof_gamma"] * (1 + 1e-9)
    assert len(descents) == (0 if skip else 1)
    if skip:
        assert r.extra["sof_started_gamma"] == r.extra["sof_gamma"] == r.gamma
        assert any("SOF-started descent was not run" in n for n in r.notes)
    else:
        assert descents[0] is not None and r.extra["sof_started_gamma"] == r.gamma


def test_cli_dynamics_flags_map_to_the_options():
    from jaxdelay.cli._design import _problem

    assert _problem("dof", 2, None, None, None)["options"].dynamics is None          # default: on for DOF
    assert _problem("dof", 2, None, None, False)["options"].dynamics is False        # --no-dynamics
    assert _problem("dof", 2, None, None, True)["options"].dynamics is True          # --dynamics (the default's name)
    with pytest.raises(InputError):
        _problem("sof", None, None, None, True)
    assert jd.synthesis.DesignOptions().dynamics_on(True) and not jd.synthesis.DesignOptions().dynamics_on(False)


def test_shifted_loop_moves_every_root_by_the_margin():
    """det(λI − A − A_h e^{−λh}) at λ equals the shifted loop's at λ + σ (closed form of x̃ = e^{σt}x)."""
    rng = np.random.default_rng(3)
    A, Ah = rng.standard_normal((3, 3)), rng.standard_normal((3, 3))
    h, sig = 0.37, 0.21
    As, Ahs = (np.asarray(M) for M in _shifted(A, Ah, h, sig))
    for lam in (0.3 + 1.1j, -0.8 + 0.2j, 2.0 + 0.0j):
        d0 = np.linalg.det(lam * np.eye(3) - A - Ah * np.exp(-lam * h))
        mu = lam + sig
        d1 = np.linalg.det(mu * np.eye(3) - As - Ahs * np.exp(-mu * h))
        assert abs(d1 - d0) <= 1e-12 * (1 + abs(d0))


def _fake_norm_design(F_sof_holder):
    """A norm design that returns the SOF gain embedded with small random B_c, C_c (a stable, certifiable
    dynamic controller near the SOF one), without JAX: the plumbing of the dynamics-started design."""
    def fake(system, h_max, nc, *, static_gains=None, seed=0, **kw):
        F = np.asarray(static_gains[0], float)
        Fbar = embed_static(F, nc, a=2.0, spread=1e-3, rng=np.random.default_rng(seed))
        F_sof_holder.append(F)
        return NormDesignResult(Controller.from_Fbar(Fbar, system.m, system.p, "dof"), 0.0, nc, h_max, True,
                                np.zeros(1), [], 1, 0.0, "fake (SOF embedded)", [], 0.0)
    return fake


@pytest.mark.parametrize("seed,n,p,vertices", [(11, 2, 1, 1), (13, 2, 1, 2)])
def test_generated_plant_dof_never_worse_than_sof_plumbing(monkeypatch, seed, n, p, vertices):
    """Generated open-loop-unstable plants (partial measurement for n = 2): the default DOF design with the
    dynamics-started branch (its norm design replaced by a fixed candidate) is certified, verified, never
    above the SOF design of the same run, reports both DOF γ, and returns the smaller of them."""
    from jaxdelay.synthesis import _norm_design

    seen = []
    monkeypatch.setattr(_norm_design, "norm_design", _fake_norm_design(seen))
    s = _generated(seed, n, p, vertices)
    r = jd.design(jd.Problem(s, jd.Dynamic(1), jd.DelayBounds(h_max=0.2)), method=jd.Descent(max_iter=6, starts=1))
    assert seen, "the dynamics-started design did not run"
    assert r.certified and verify(s, r.certificate).certified and r.certificate.nc == 1
    sof, g1, g2 = r.extra["sof_gamma"], r.extra["sof_started_gamma"], r.extra["dynamics_started_gamma"]
    assert sof is not None and r.gamma <= sof * (1 + 1e-9)
    got = [g for g in (g1, g2) if g is not None]
    assert got and r.gamma <= min(got) * (1 + 1e-9)


@pytest.mark.parametrize("at_h_max", ["sg", "cd", "none"])
def test_small_gain_controller_certified_at_h_max_first(monkeypatch, at_h_max):
    """Where the small-gain objective proved nothing, both norm designs' controllers are certified at h_max
    first; the continuation in h_max (the long part) runs only where neither certified there, the small-gain
    controller's first, the constant-delay one's where the first did not win. Plumbing: two fixed candidates (the SOF gain embedded), the certification at h_max made
    to fail for each but ``at_h_max`` ("sg", "cd" or "none"); every γ is the exact verifier's."""
    from jaxdelay.synthesis import _norm_design

    made, continued = {}, []

    def fake(system, h_max, nc, *, static_gains=None, small_gain=None, **kw):
        key = "sg" if small_gain is not None else "cd"
        Fbar = embed_static(np.asarray(static_gains[0], float), nc, a=2.0 if key == "sg" else 3.0, spread=1e-3,
                            rng=np.random.default_rng(len(made)))
        made[key] = Controller.from_Fbar(Fbar, system.m, system.p, "dof")
        levels = [(small_gain, 1.1 * small_gain)] if key == "sg" else []  # 10 % above its level: proved nothing
        return NormDesignResult(made[key], 0.0, nc, h_max, True, np.zeros(1), [], 1, 0.0, key, [], 0.0, levels)

    real_cert, real_cont = _norm_design.certify_controller, _dof._continued_in_h

    def cert(system, controller, h, *a, **kw):
        fails = any(controller is made[k] for k in made if k != at_h_max)
        return (None, controller, jd.types.SolveCount(), ["made to fail"]) if fails and h == 0.3 else \
            real_cert(system, controller, h, *a, **kw)

    def cont(system, controller, *a, **kw):
        continued.append(controller)
        return real_cont(system, controller, *a, **kw)

    monkeypatch.setattr(_dof, "_norm_design", lambda system, h, nc, opts, kw: fake(system, h, nc, **kw))
    monkeypatch.setattr(_norm_design, "certify_controller", cert)
    monkeypatch.setattr(_dof, "_continued_in_h", cont)
    s = jd.load_system("paper:2")
    r = jd.design(jd.Problem(s, jd.Dynamic(1), jd.DelayBounds(h_max=0.3)), method=jd.Descent(max_iter=4, starts=1))
    assert set(made) == {"sg", "cd"}
    assert r.certified and verify(s, r.certificate).certified and r.gamma <= r.extra["sof_gamma"] * (1 + 1e-9)
    g = r.extra["dynamics_started_gamma"]
    if at_h_max != "none":
        assert continued == [] and g is not None and r.extra["norm_design"]["origin"] == at_h_max
    else:
        assert continued[:1] == [made["sg"]] and continued[1:] in ([], [made["cd"]])  # the small-gain one's first
        if len(continued) == 1:  # it won: the record is its own
            assert g is not None and r.extra["norm_design"]["origin"] == "sg"


@pytest.mark.slow  # the norm design compiles its objective for the plant's shape: minutes on 2 loaded cores
@pytest.mark.parametrize("seed,n,p,vertices", [(11, 2, 1, 1)])
def test_generated_plant_dof_never_worse_than_sof(seed, n, p, vertices):
    """As above with the real norm design: certified, verified, never above the SOF of the same run."""
    s = _generated(seed, n, p, vertices)
    r = jd.design(jd.Problem(s, jd.Dynamic(1), jd.DelayBounds(h_max=0.2)), method=jd.Descent(max_iter=6, starts=1))
    assert r.certified and verify(s, r.certificate).certified
    assert r.gamma <= r.extra["sof_gamma"] * (1 + 1e-9)
    assert "dynamics_started_gamma" in r.extra and r.extra["norm_design"]["margin"] >= 0
    from jaxdelay.bounds import frozen_norm

    lb = frozen_norm(r.certificate.plant(s), r.certificate.gain(), 0.2)  # its own loop's constant-delay norm
    assert math.isfinite(lb) and lb <= r.gamma * (1 + 1e-6)


def test_small_gain_system_is_the_delay_channel_closed_form():
    """(w, q) ↦ (z, γ̂h·ẋ) of ẋ = (A + A_h)x − A_h q + B w, z = Cx + Dw, scaled by τ (q ↦ q/τ,
    ẋ ↦ τẋ): C(sI − M)⁻¹B + D of _small_gain equals the transfer written out by hand (ẋ = sX) at a few frequencies."""
    from jaxdelay._system import ClosedLoop
    from jaxdelay.synthesis._norm_design import _small_gain

    rng = np.random.default_rng(5)
    n, q, r = 3, 2, 2
    A, Ah = rng.standard_normal((n, n)), 0.3 * rng.standard_normal((n, n))
    B, C, D = rng.standard_normal((n, q)), rng.standard_normal((r, n)), rng.standard_normal((r, q))
    gh, tau = 0.7, np.array([1.7, 0.4, 2.5])
    sg = _small_gain(ClosedLoop(A, Ah, B, C, D), gh, tau)
    for w in (0.0, 0.4, 3.0):
        s = 1j * w
        X = np.linalg.solve(s * np.eye(n) - A - Ah, np.hstack([B, -Ah]))   # X per unit input (w, q)
        G = np.vstack([C @ X + np.hstack([D, np.zeros((r, n))]), gh * s * X])
        want = np.diag(np.r_[np.ones(r), tau]) @ G @ np.diag(np.r_[np.ones(q), 1 / tau])
        got = np.asarray(sg.C) @ np.linalg.solve(s * np.eye(n) - np.asarray(sg.A), np.asarray(sg.B)) + np.asarray(sg.D)
        np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-12)
