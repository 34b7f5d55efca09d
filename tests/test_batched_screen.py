"""Screening of gain batches: polytope points, frozen loops, stability flags, γ lower bounds."""
import jax
import numpy as np
import pytest

import jaxdelay
from jaxdelay import closed_loop
from jaxdelay.batched import (hinf_norm, polytope_points, frozen_loops, screen, simulated_gain, spectral_abscissa,
                              delay_profile, switching_schedule)


def test_polytope_points():
    P = polytope_points(3, n_samples=5, n_edge=2, seed=1)
    assert P.shape == (3 + 3 * 2 + 5, 3)
    np.testing.assert_allclose(P.sum(axis=1), 1.0)
    assert (P >= 0).all()
    np.testing.assert_array_equal(P[:3], np.eye(3))
    assert polytope_points(1).tolist() == [[1.0]]


def test_frozen_loops_equal_closed_loop_of_combined_plant():
    s = jaxdelay.load_system("paper:1")
    F = np.array([[[1.0, -2.0]], [[0.5, 0.3]]])
    alpha = polytope_points(s.n_vertices, n_samples=3)
    cl = frozen_loops(s, F, alpha)
    assert cl.A.shape == (2, len(alpha), s.n, s.n)
    for i in range(2):
        for j, a in enumerate(alpha):
            ref = closed_loop(s.at(a), F[i])
            for got, want in zip(cl, ref):
                np.testing.assert_allclose(np.asarray(got[i, j]), want, atol=1e-12)


def test_screen_paper2():
    s = jaxdelay.load_system("paper:2")
    F = np.array([[[-7.1, 0.45]], [[5.0, 0.0]]])
    r = screen(s, F, 0.51, n_delays=6)
    assert r.stable.tolist() == [True, False]
    assert r.abscissa.shape == (2, 1, 6) and r.hinf.shape == (2, 1, 6)
    # independent: loop over the delays with the contract functions one point at a time
    cl = jaxdelay.closed_loop_batch(s, F[0])
    A, Ah, B, C, D = (np.asarray(M)[0] for M in cl)
    a_loop = [float(spectral_abscissa(A, Ah, h)) for h in np.asarray(r.delays)]
    g_loop = [float(hinf_norm(A, Ah, B, C, D, h)) for h in np.asarray(r.delays)]
    np.testing.assert_allclose(np.asarray(r.abscissa[0, 0]), a_loop, atol=1e-12)
    assert abs(float(r.gamma_lower[0]) - max(g_loop)) < 1e-10
    assert float(r.abscissa_max[0]) == pytest.approx(max(a_loop), abs=1e-12)
    assert np.isinf(float(r.gamma_lower[1])) and float(r.abscissa_max[1]) > 0
    # the paper's certified γ = 2.09 at h_max = 0.51 must not be below the lower bound
    assert float(r.gamma_lower[0]) <= 2.09


def test_profiles():
    h = delay_profile("sawtooth", 0.5, 0.2, 1000, 0.01)
    assert h.min() >= 0 and h.max() <= 0.5
    assert np.diff(h).max() <= 0.2 * 0.01 + 1e-12
    hr = delay_profile("random", 0.5, 0.3, 2000, 0.01, seed=3)
    assert hr.min() >= 0 and hr.max() <= 0.5 and np.diff(hr).max() <= 0.3 * 0.01 + 1e-12
    assert (delay_profile("constant", 0.4, None, 10, 0.1) == 0.4).all()
    assert switching_schedule(2, 10, 0.5, 1.0).tolist() == [0, 0, 1, 1, 0, 0, 1, 1, 0, 0]


def test_simulated_gain_is_a_lower_bound_that_approaches_hinf():
    # constant delay, one vertex: the finite-horizon gain ≤ ‖G‖∞ and power iteration approaches it
    s = jaxdelay.load_system("paper:2")
    F = np.array([[-7.1, 0.45]])
    hmax = 0.5
    res = simulated_gain(s, F, hmax, None, T=30.0, dt=0.02, iters=8, profile="constant")
    cl = jaxdelay.closed_loop_batch(s, F)
    g = float(hinf_norm(*(np.asarray(M)[0] for M in cl), hmax))
    assert res.history.shape == (8,)
    assert np.all(np.diff(np.asarray(res.history)) > -1e-9)      # power iteration is monotone
    assert float(res.gain) <= g * (1 + 1e-3)
    assert float(res.gain) >= 0.9 * g
