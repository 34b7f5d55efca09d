"""A PID with a filtered derivative for a lightly damped mass-spring whose force arrives late
(``example:pid-input-delay``): every certified (K_p, K_i, K_d) of a grid lies inside the plant's constant-delay
stabilising region, computed by the crossing-frequency method and checked against jaxdelay.delay_margin of
the closed loop formed by hand; a designed PID certifies and lies inside it."""
from __future__ import annotations

import cmath
import math

import numpy as np
import pytest
from numpy.polynomial import polynomial as P

import jaxdelay as jd

# x'' = −x − 0.1 x' + u(t − h) + w, y = z = x; the PID's derivative filter pole
OMEGA2, ZETA2, POLE = 1.0, 0.1, 5.0
H_MAX = 0.3


def pid_margin(kp, ki, kd):
    """The constant-delay margin of u = K_p y + K_i ∫y + K_d N s/(s + N) y on this plant, by hand.

    With D(s) = s (s + N)(s² + 0.1 s + 1) and Q(s) = K_p s (s + N) + K_i (s + N) + K_d N s², the loop's
    characteristic function is D(s) − e^{−sh} Q(s). 0 when D − Q (h = 0) is not Hurwitz. A root s = jω crosses
    where |D(jω)| = |Q(jω)| (a polynomial in ω², from D(s)D(−s) − Q(s)Q(−s)), at the delay h with
    e^{−jωh} = D(jω)/Q(jω); the margin is the smallest such h > 0 (∞ when no root crosses)."""
    D = P.polymul(P.polymul([0.0, 1.0], [POLE, 1.0]), [OMEGA2, ZETA2, 1.0])
    Q = P.polyadd(P.polyadd(kp * P.polymul([0.0, 1.0], [POLE, 1.0]), ki * np.array([POLE, 1.0])),
                  kd * POLE * np.array([0.0, 0.0, 1.0]))
    if np.roots(P.polysub(D, Q)[::-1]).real.max() >= 0:
        return 0.0
    mirror = lambda c: c * (-1.0) ** np.arange(len(c))  # c(s) ↦ c(−s)
    E = P.polysub(P.polymul(D, mirror(D)), P.polymul(Q, mirror(Q)))  # even in s; s² = −ω²
    in_w2 = np.array([E[2 * k] * (-1) ** k for k in range((len(E) + 1) // 2)])
    best = math.inf
    for u in np.roots(in_w2[::-1]):
        if abs(u.imag) > 1e-9 * max(1.0, abs(u)) or u.real <= 0:
            continue
        w = math.sqrt(u.real)
        phase = cmath.phase(P.polyval(1j * w, D) / P.polyval(1j * w, Q))
        h = (-phase) % (2 * math.pi) / w
        best = min(best, h if h > 0 else 2 * math.pi / w)
    return best


def loop_by_hand(kp, ki, kd):
    """(A, A_h) of the loop in the states (x, x', ∫y, y/(s + N)): the whole control force acts h late."""
    A = np.array([[0.0, 1.0, 0.0, 0.0], [-OMEGA2, -ZETA2, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0], [1.0, 0.0, 0.0, -POLE]])
    Ah = np.zeros((4, 4))
    Ah[1] = [kp + POLE * kd, 0.0, ki, -POLE ** 2 * kd]
    return A, Ah


def test_hand_margin_matches_delay_margin_of_the_loop_formed_by_hand():
    for k in ((0.0, -1e-3, -1.0), (-1.0, -0.2, -2.0), (0.5, -0.1, -1.0), (0.0, -0.05, -4.0)):
        got = float(np.asarray(jd.delay_margin(*loop_by_hand(*k))).reshape(-1)[0])
        assert got == pytest.approx(pid_margin(*k), rel=1e-6), k


def test_the_example_is_the_plant_of_the_hand_computation():
    system = jd.load_system("example:pid-input-delay")
    pid = jd.PID(POLE).bind(system)
    v = pid.augment(system).vertex(0)
    F = pid.gain_of(-0.5, -0.1, -1.5)
    A, Ah = loop_by_hand(-0.5, -0.1, -1.5)
    # the package's closed loop (A + B_u F̄ C_y, A_h + B_uh F̄ C_y on the augmented plant) is the hand-formed one
    assert np.allclose(np.asarray(v.A) + np.asarray(v.Bu) @ F @ np.asarray(v.Cy), A)
    assert np.allclose(np.asarray(v.Ah) + np.asarray(v.Buh) @ F @ np.asarray(v.Cy), Ah)


def test_every_certified_pid_gain_is_in_the_constant_delay_stabilising_region():
    system = jd.load_system("example:pid-input-delay")
    pid = jd.PID(POLE).bind(system)
    # a product grid (K_i = 0.1 or K_d = 0.5: unstable at h = 0; K_d = −4: margins 0.25–0.28, just below h_max)
    # and one gain well inside the region (margin 0.87)
    grid = [(kp, ki, kd) for kp in (0.0, -1.0) for ki in (0.1, -0.05) for kd in (0.5, -4.0)] + [(0.0, -0.05, -1.0)]
    certified, outside = 0, 0
    for k in grid:
        margin = pid_margin(*k)
        outside += margin <= H_MAX
        a = jd.analyze(system, pid.controller(pid.gain_of(*k)), H_MAX)
        if a.certified:
            certified += 1
            assert margin > H_MAX, (k, margin)
    assert certified >= 1 and outside == 8   # both sides of the region were probed


@pytest.mark.slow
def test_a_designed_pid_certifies_and_lies_in_the_region():
    system = jd.load_system("example:pid-input-delay")
    r = jd.design(jd.Problem(system, jd.PID(POLE), jd.DelayBounds(H_MAX)), method=jd.Descent(max_iter=8, starts=2))
    assert r.certified and jd.verify(system, r.certificate).certified
    g = jd.PID(POLE).bind(system).gains(r.certificate.gain())
    assert pid_margin(g["Kp"][0, 0], g["Ki"][0, 0], g["Kd"][0, 0]) > H_MAX
