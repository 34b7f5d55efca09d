"""The norm (dynamics-started) design of a structured controller: the minimisation in θ of F̄(θ) stays in the
structure and improves on the structured descent's start (constant-delay H∞ norm by a frequency sweep of the
closed loop formed by hand), its controller certifies in its structure, and NormDesign designs a certified PI."""
from __future__ import annotations

import json

import numpy as np
import pytest

import jaxdelay as jd
from jaxdelay.certificate import from_dict
from jaxdelay.synthesis._norm_design import certify_controller, norm_design
from jaxdelay.synthesis._start import search_start

# ẋ = −a x + b u(t − h) + w, y = x, z = x: the input acts late (Buh = b, Bu = 0)
A_, B_ = 0.5, 1.0
H_MAX = 0.4


def plant():
    return jd.make_system(A=[[-A_]], Ah=[[0.0]], Bw=[[1.0]], Bu=[[0.0]], Buh=[[B_]], Cz=[[1.0]], Du=[[0.0]],
                          Dzw=[[0.0]], Cy=[[1.0]], Dyw=[[0.0]])


def loop_by_hand(F):
    """(A, A_h, B, C) of the loop of F̄ = [[D_c, C_c], [B_c, A_c]] (u = D_c y + C_c x_c, ẋ_c = B_c y + A_c x_c)
    on this plant: the input, so all of D_c y + C_c x_c, arrives h late; the controller's own state does not."""
    (dc, cc), (bc, ac) = np.asarray(F, float)
    A = np.array([[-A_, 0.0], [bc, ac]])
    Ah = np.array([[B_ * dc, B_ * cc], [0.0, 0.0]])
    return A, Ah, np.array([[1.0], [0.0]]), np.array([[1.0, 0.0]])


def swept_norm(F) -> float:
    """max over 21 delays in [0, h_max] and a log frequency grid of |G(jω)|, G = C (sI − A − A_h e^{−sh})⁻¹ B;
    inf unless the loop is stable at every constant delay up to h_max (jaxdelay.delay_margin)."""
    A, Ah, B, C = loop_by_hand(F)
    if not float(np.asarray(jd.delay_margin(A, Ah)).reshape(-1)[0]) > H_MAX:
        return np.inf
    s = 1j * np.concatenate([[0.0], np.logspace(-3, 3, 1500)])[:, None, None]
    peak = 0.0
    for h in np.linspace(0.0, H_MAX, 21):
        G = C @ np.linalg.solve(s * np.eye(2) - A - Ah * np.exp(-s * h), B)   # one 2 × 2 solve per frequency
        peak = max(peak, float(np.abs(G).max()))
    return peak


def test_structured_norm_design_stays_in_the_structure_and_is_no_worse_than_the_descent_start():
    """A first-order controller D_c + C_c/(s − A_c) with B_c = 1 fixed (a Masked structure, n_c = 1)."""
    system = plant()
    st = jd.Masked([[True, True], [False, True]], [[0.0, 0.0], [1.0, 0.0]], nc=1).bind(system)
    # the structured descent's first start: the best gain of the structured screen
    start = search_start(st.augment(system), H_MAX, keep=1, seed=0, structure=st)[0][1]
    nd = norm_design(system, H_MAX, st.nc, structure=st, starts=[start], static_gains=(), max_iter=10)
    F = nd.controller.Fbar
    assert st.violation(F, rtol=0.0) is None and F[1, 0] == 1.0   # B_c exactly at its value
    got, before = swept_norm(F), swept_norm(start)
    assert nd.stable and np.isfinite(before)
    assert got <= before
    assert got == pytest.approx(nd.norm, rel=2e-2)         # the reported lower bound is this controller's norm


def test_a_pi_norm_design_certifies_in_its_structure():
    """The norm-designed PI certified as the dynamics-started design certifies it: in its own coordinates (the
    balancing of the controller state, which would move B_c = 1 and A_c = 0, is skipped), with the structure
    stored, through the certificate loader's structure check."""
    system = plant()
    pi = jd.PI().bind(system)
    nd = norm_design(system, H_MAX, pi.nc, structure=jd.PI(), static_gains=(), max_iter=10)
    cert, ctrl, _, why = certify_controller(system, nd.controller, H_MAX, None, "corollary2", lower_bound=nd.norm,
                                            structure=pi)
    assert cert is not None, why
    assert np.array_equal(ctrl.Fbar, nd.controller.Fbar) and pi.violation(cert.gain(), rtol=0.0) is None
    assert cert.gamma >= swept_norm(cert.gain()) * (1 - 1e-3)   # a certified γ bounds every frozen loop's norm
    data = json.loads(json.dumps(dict(cert.to_dict(), structure=jd.PI().to_dict())))
    assert jd.verify(system, from_dict(data, "c.json")).certified


@pytest.mark.slow
def test_norm_design_designs_a_certified_pi():
    system = plant()
    r = jd.design(jd.Problem(system, jd.PI(), jd.DelayBounds(H_MAX)),
                  method=jd.NormDesign(jd.Descent(max_iter=4, starts=1)))
    assert r.certified and jd.verify(system, r.certificate).certified
    assert r.extra["dynamics_started_gamma"] is not None   # the norm design's own controller certified too
    assert r.extra["norm_design"]["stable"]
    assert r.certificate.extra["structure"]["kind"] == "pi"
    assert jd.PI().bind(system).violation(r.certificate.gain()) is None


def test_norm_design_refuses_a_structure_of_another_order():
    with pytest.raises(jd.InputError) as e:
        norm_design(plant(), H_MAX, 2, structure=jd.PI())
    assert e.value.field == "structure"
