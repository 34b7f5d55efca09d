"""The fixed-gain SDP written straight into conic data (jaxdelay.lmi._conic) against the same SDP stated
in cvxpy, on generated plants (open-loop unstable vertices, partial measurements, n up to 6) and every
condition family; and the self-check that sends a builder which does not broadcast over stacks to cvxpy."""
import dataclasses

import numpy as np
import pytest

from jaxdelay import augment, make_system
from jaxdelay.lmi import _cache
from jaxdelay.lmi._builders import get_problem
from jaxdelay.lmi._conic import FixedGainData
from jaxdelay.lmi.conditions import NUMPY, PaperCondition, get_condition, omega_hat

CLARABEL = ["CLARABEL"]


@pytest.fixture(autouse=True)
def fresh_cache():
    _cache.clear()
    yield
    _cache.clear()


def generated_plant(n, p, seed, vertices=2):
    """A polytopic plant with p < n measured outputs, closed by a known gain F to a stable loop at every
    vertex (A_i = A_cl,i − B_u F C_y with A_cl,i Hurwitz), its first vertex open-loop unstable (draws are
    repeated until it is)."""
    rng = np.random.default_rng(seed)
    m = 1
    while True:
        Bu = rng.normal(size=(n, m))
        Cy = np.hstack([np.eye(p), 0.3 * rng.normal(size=(p, n - p))])
        F = 3.0 * rng.normal(size=(m, p))
        A = []
        for i in range(vertices):
            X = rng.normal(size=(n, n))
            Acl = 0.5 * X - (0.5 * np.abs(np.linalg.eigvals(X)).max() + 1.0 + i) * np.eye(n)
            A.append(Acl - Bu @ F @ Cy)
        if np.linalg.eigvals(A[0]).real.max() > 0:
            break
    return make_system(vertices=[{"A": Ai, "Ah": 0.1 * rng.normal(size=(n, n))} for Ai in A], Bw=rng.normal(size=(n, 1)),
                       Bu=Bu, Cz=rng.normal(size=(1, n)), Du=0.2 * rng.normal(size=(1, m)), Dzw=np.zeros((1, 1)), Cy=Cy,
                       Dyw=0.1 * rng.normal(size=(p, 1))), F


def _both(plant, cond, F, h, d):
    """(γ² on the conic data, γ² on the cvxpy statement, the conic problem) with Clarabel."""
    prob = get_problem(plant, cond)
    st, att = prob.solve(F, h, d, chain=CLARABEL, lead="CLARABEL")   # Clarabel, whatever the size rule says
    g_conic = prob.values()["gamma2"]
    assert prob.conic.stackable and att[0].solver == "CLARABEL"
    _cache.clear()
    ref = get_problem(plant, cond)
    ref.conic.stackable = False            # the cvxpy statement
    st2, _ = ref.solve(F, h, d, chain=CLARABEL)
    return st, g_conic, st2, ref.values()["gamma2"], prob


CASES = [("corollary1", None, None), ("theorem1", 0.3, None), ("wirtinger", None, None), ("wirtinger", 0.3, -0.3),
         ("bessel-legendre-2", 0.3, None)]


@pytest.mark.parametrize("n,p,seed", [(2, 1, 0), (3, 1, 1), (4, 2, 2), (6, 2, 3)])
@pytest.mark.parametrize("name,d,d_min", CASES, ids=[f"{c}-{d}-{m}" for c, d, m in CASES])
def test_conic_data_matches_the_cvxpy_statement(n, p, seed, name, d, d_min):
    """Both statements solved by Clarabel return a point or neither does, with the same γ² (1e-5 relative:
    two solver optima at its default tolerances; 1e-3 where one of them is only optimal_inaccurate); the
    first vertex is open-loop unstable."""
    if name != "corollary1" and name != "theorem1" and n > 4:
        pytest.skip("Wirtinger / order 2 at n = 6: Clarabel alone takes 5-15 s per solve; n ≤ 4 covers the builders")
    s, F = generated_plant(n, p, seed)
    assert np.linalg.eigvals(s.vertex(0).A).real.max() > 0
    cond = get_condition(name, dof=False, d=d, d_min=d_min)
    st, g, st2, g2, _ = _both(s, cond, F, 0.3, d)
    point = ("optimal", "optimal_inaccurate")
    assert (st in point) == (st2 in point), (st, st2)
    if st in point:
        # the order-2 split-interval SDP (105 unknowns at n = 2) leaves the two optima 1.4e-5 apart (n = 2, seed 0)
        tight = 1e-4 if name.startswith("bessel-legendre") else 1e-5
        assert g == pytest.approx(g2, rel=tight if st == st2 == "optimal" else 1e-3), (st, st2)


def test_conic_data_of_a_dof_controller():
    """Corollary 2 (the augmented plant, a 2-state controller) on a generated 3-state plant."""
    s, F = generated_plant(3, 1, 5)
    nc = 2
    aug = augment(s, nc)
    Fbar = np.zeros((aug.m, aug.p))
    Fbar[:s.m, :s.p] = F                   # D_c = F
    Fbar[s.m:, s.p:] = -2.0 * np.eye(nc)   # A_c Hurwitz, B_c = C_c = 0
    cond = get_condition("corollary2", dof=True)
    st, g, st2, g2, _ = _both(aug, cond, Fbar, 0.3, None)
    assert st == st2 == "optimal" and g == pytest.approx(g2, rel=1e-5)


@dataclasses.dataclass(frozen=True)
class _IndexesP(PaperCondition):
    """Corollary 1 with a builder that indexes P as a 2-D array (P[:n, :n]): right for one matrix, wrong
    for a stack (it slices the stack axis)."""

    def negative(self, vertex, F, lk, coef, gamma2, *, shift=None, ops=None):
        n = np.shape(vertex.A)[-1]
        P = lk["P"][:n, :n]
        return [("Omega", omega_hat(vertex, F, P, None, lk["R"], lk["S"], coef["h_inv2"], gamma2, ops=ops))]


def test_a_builder_that_does_not_broadcast_goes_to_cvxpy():
    s, F = generated_plant(3, 1, 1)
    bad = _IndexesP(rate_bound=False, dof=False)
    fg = FixedGainData(s, bad, 1e-7)
    coef = bad.coefficients(0.3, None, NUMPY)
    assert fg.data(F, coef) is None and not fg.stackable      # caught by the check against the plain evaluation
    prob = get_problem(s, bad)
    st, att = prob.solve(F, 0.3, None, chain=CLARABEL)
    _cache.clear()
    good = get_problem(s, PaperCondition(rate_bound=False, dof=False))
    st2, _ = good.solve(F, 0.3, None, chain=CLARABEL)
    assert st == st2 == "optimal" and [a.solver for a in att] == ["CLARABEL"]
    assert prob.values()["gamma2"] == pytest.approx(good.values()["gamma2"], rel=1e-5)


def test_a_non_finite_gain_is_left_to_cvxpy():
    s, F = generated_plant(2, 1, 0)
    fg = FixedGainData(s, PaperCondition(rate_bound=False, dof=False), 1e-7)
    coef = PaperCondition(rate_bound=False, dof=False).coefficients(0.3, None, NUMPY)
    assert fg.data(np.full_like(F, np.nan), coef) is None and fg.stackable


def test_psd_rows_are_a_congruence_of_the_block():
    """psd_rows(scaled=True) writes D (sign·M(x) − εI) D ⪰ 0, D = diag(congruence_scaling(M)), and sign·M(x) − εI ⪰ 0
    without: at random points its slack is the matrix evaluated directly, or that congruence of it (the same inertia,
    by Sylvester's law: the same feasible set); the rows of a block whose entries span 10⁻³–10⁴ (a gain ~10⁴ in the
    loop) come out of one magnitude."""
    from jaxdelay.lmi._conic import congruence_scaling, psd_rows, svec

    rng = np.random.default_rng(7)
    k, K, eps = 5, 6, 1e-7
    scale = np.diag(10.0 ** np.array([-3.0, 0.0, 2.0, 4.0, 1.0]))
    M = np.array([scale @ rng.normal(size=(k, k)) @ scale for _ in range(K + 1)])
    A, b, order = psd_rows(M, -1.0, eps, scaled=True)
    A0, b0, _ = psd_rows(M, -1.0, eps)                       # the plain rows: d = 1
    d = congruence_scaling(0.5 * (M + np.swapaxes(M, 1, 2)))   # of the symmetrised block, as psd_rows takes it
    rk, sk = svec(k)
    for _ in range(3):
        x = rng.normal(size=K)
        Mx = M[0] + np.tensordot(x, M[1:] - M[0], 1)
        ref = -0.5 * (Mx + Mx.T) - eps * np.eye(k)
        got = np.zeros(k * k)
        got[rk] = (b - A @ x) / sk
        got = got.reshape(k, k, order="F")
        got = np.triu(got) + np.triu(got, 1).T
        want = np.diag(d) @ ref @ np.diag(d)
        plain = np.zeros(k * k)
        plain[rk] = (b0 - A0 @ x) / sk
        plain = plain.reshape(k, k, order="F")
        assert np.allclose(np.triu(plain) + np.triu(plain, 1).T, ref, rtol=1e-10, atol=1e-12 * np.abs(ref).max())
        assert order == k and np.allclose(got, want, rtol=1e-10, atol=1e-12 * np.abs(want).max())
        assert np.array_equal(np.sign(np.linalg.eigvalsh(got)), np.sign(np.linalg.eigvalsh(ref)))
    C = np.abs(0.5 * (M + np.swapaxes(M, 1, 2))).max(axis=0)
    rows = lambda X: np.abs(X).max(axis=1)
    assert rows(C).max() / rows(C).min() > 1e6
    assert rows(np.diag(d) @ C @ np.diag(d)).max() / rows(np.diag(d) @ C @ np.diag(d)).min() < 10
