"""``jaxdelay bench --section soundness`` (issue 15): a small campaign through the CLI; every
certificate it makes passes all three checks, and every registered condition family is offered."""
import json

import numpy as np
import pytest

from benchmarks.sections import soundness
from jaxdelay.lmi.conditions import families


def test_every_registered_family_and_both_kinds_are_offered():
    for dof in (False, True):
        for d in (None, 0.5):
            conds = soundness.conditions(dof, d)
            assert {c.family for c in conds} == set(families()), (dof, d)
            assert all(c.dof == dof and c.rate_bound == (d is not None) for c in conds)


def test_random_plants_are_what_the_campaign_says():
    seen = set()
    for seed in range(12):
        s, F, desc = soundness.random_plant(seed)
        assert 1 <= s.n <= 4 and 1 <= s.n_vertices <= 3
        assert s.non_affine_products() == []          # one side of B_u F C_y varies: vertex LMIs are a proof
        seen.add("unstable" in desc)
        from jaxdelay._system import closed_loop
        for v in s.vertices():                        # the drawn gain stabilises every vertex at h = 0
            assert np.linalg.eigvals(closed_loop(v, F).A).real.max() < 0
    assert seen == {True, False}


@pytest.mark.slow  # two hinf_norm compilations (minutes on a loaded 2-core machine)
def test_padding_keeps_the_hinf_norm():
    """The padded loop (decoupled stable states, zero columns/rows) has the loop's own H∞ norm."""
    import jax.numpy as jnp
    from jaxdelay import hinf_norm
    from jaxdelay._system import closed_loop_batch

    s, F, _ = soundness.random_plant(3)
    cl = closed_loop_batch(s, F)
    own = np.asarray(hinf_norm(*(jnp.asarray(M) for M in cl), jnp.full(s.n_vertices, 0.3)))
    pad = soundness._pad_loops(cl)
    padded = np.asarray(hinf_norm(*(jnp.asarray(M[: s.n_vertices]) for M in pad), jnp.full(s.n_vertices, 0.3)))
    np.testing.assert_allclose(padded, own, rtol=1e-6)


@pytest.mark.slow
def test_small_campaign_through_the_cli(cli):
    code, out, err = cli("bench", "--section", "soundness", "--count", "5", "--json")
    assert code == 0, err
    rows = {r["function"]: r for r in json.loads(out)["rows"]}
    fixed = rows["soundness fixed"]
    assert fixed["tried"] == 5 and fixed["certified"] >= 3 and fixed["false"] == 0, fixed
    assert {c.split("/")[1] for c in fixed["covered"]} == {"sof", "dof"}
    assert 0 < fixed["max_norm_ratio"] <= 1 + soundness.NORM_TOL
    assert 0 < fixed["max_sim_ratio"] <= 1 + soundness.SIM_TOL
    assert rows["soundness design"]["false"] == 0


def test_fine_simulation_fallback_against_scipy_and_divergence():
    """The campaign's NumPy fallback (used when the jitted simulation diverges on a stiff loop):
    ‖z‖/‖w‖ of one disturbance against scipy's solve_ivp on a delay-free loop (A_h = 0), 1e-3
    relative; an unstable loop gives a huge ratio."""
    import math

    from scipy.integrate import solve_ivp

    from benchmarks.sections import soundness as S

    steps = 200
    rng = np.random.default_rng(0)
    w0 = rng.normal(size=(steps, 2))
    cl = [np.array([[[-2.0]]]), np.zeros((1, 1, 1)), np.array([[[1.0, 0.0]]]), np.array([[[1.0]]]), np.zeros((1, 1, 2))]
    vtx = np.zeros(steps, int)
    got = S._fine_ratio(cl, vtx, 0.5, None, w0, 0)
    T = steps * S.SIM_DT
    wf = lambda t: w0[min(int(t / S.SIM_DT), steps - 1), 0]
    sol = solve_ivp(lambda t, x: [-2.0 * x[0] + wf(t), x[0] ** 2], (0, T), [0.0, 0.0], max_step=S.SIM_DT / 20, rtol=1e-10, atol=1e-12)
    ref = math.sqrt(sol.y[1, -1] / (S.SIM_DT * np.sum(w0 ** 2)))  # ‖w‖ counts both inputs
    assert got == pytest.approx(ref, rel=1e-3)
    cl[0] = np.array([[[3.0]]])  # unstable: the measured gain explodes (e^{3T}), so the case would count as false
    assert S._fine_ratio(cl, vtx, 0.5, None, w0, 0) > 100


def test_fine_simulation_step_follows_the_fastest_mode():
    """Campaign cases 495 and 576 were flagged false: stiff designed loops (|λ| ≈ 5800 and 6800)
    whose Heun simulation diverged at SIM_DT and at SIM_DT/10. The fallback's step now follows the
    fastest mode (dt·|λ| ≤ 0.5): on ẋ = −6000 x + w, z = x it stays bounded, at most the loop's H∞
    norm 1/6000 (closed form), where the fixed factor of 10 (dt·|λ| = 12) diverges."""
    import math

    from benchmarks.sections import soundness as S

    k = S.fine_factor(6000.0)
    assert k == math.ceil(S.SIM_DT * 6000.0 / S.FINE_STEP_MODE) and S.fine_factor(1.0) == S.FINE
    steps = 100
    w0 = np.random.default_rng(1).normal(size=(steps, 1))
    cl = [np.array([[[-6000.0]]]), np.zeros((1, 1, 1)), np.ones((1, 1, 1)), np.ones((1, 1, 1)), np.zeros((1, 1, 1))]
    vtx = np.zeros(steps, int)
    assert not math.isfinite(S._fine_ratio(cl, vtx, 0.1, None, w0, 0, S.FINE))
    got = S._fine_ratio(cl, vtx, 0.1, None, w0, 0, k)
    assert 0 < got <= (1 / 6000.0) * (1 + 1e-3)


@pytest.mark.slow  # the first progress report comes after the start screen (20 s on the loaded 2-core machine)
def test_a_design_past_its_time_allowance_is_stopped_and_counted_as_such():
    """``--design-seconds``: the design is stopped at its first progress report after the allowance (here 0 s),
    no certificate is taken from it, and the campaign tallies it apart from the certified ones."""
    system, F0, _ = soundness.random_plant(3)
    cond = soundness.conditions(False, None)[0]
    assert soundness._design(system, 0.2, None, False, None, cond, max_iter=2, seconds=0.0) is soundness._TIMED_OUT
    t = {"tried": 0, "certified": 0, "false": 0, "errors": 0, "timed_out": 2, "max_norm_ratio": 0.0,
         "max_sim_ratio": 0.0, "wall_s": 0.0}
    assert "stopped at the time allowance 2" in soundness.line(t, "design")
