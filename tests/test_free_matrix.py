"""The free-matrix-based condition (jaxdelay.lmi.conditions.free_matrix, ``free-matrix``).

The inequality itself on random functions; the builder against the Bessel–Legendre builder (the
Wirtinger choice of the free matrices), affine in α and ḣ, the backends agree; the classic benchmark
certified where ``wirtinger`` is not (any rate, |ḣ| ≤ 0.8); the exact verifier accepts its
certificates from their JSON form and refuses tampered ones; the paper's certificates embed; a
design under it.
"""
import json

import cvxpy as cp
import numpy as np
import pytest
from numpy.polynomial import legendre as npleg

from jaxdelay import load_system, make_system
from jaxdelay.certificate import from_dict
from jaxdelay.errors import InputError
from jaxdelay.lmi._embed import embed_certificate
from jaxdelay.lmi.analysis import analyze
from jaxdelay.lmi.conditions import EXACT, NUMPY, get_condition, jax_ops
from jaxdelay.lmi.conditions.bessel_legendre import _Layout, bl_matrix, piece_omegas, s_tilde
from jaxdelay.lmi.conditions.free_matrix import fmb_terms, wirtinger_choice
from jaxdelay.synthesis import design
from jaxdelay.verification import _frac, verify

from test_bessel_legendre import _rand_lk, _rand_vertex, _random_curve

CLARABEL = ["CLARABEL"]


@pytest.mark.parametrize("seed", range(4))
def test_free_matrix_inequality_on_random_functions(seed):
    """−∫ẋ'Wẋ ≤ ϖ'[(b−a)(Z₁₁ + Z₂₂/3) + He(N₁Π₁ + N₂Π₂)]ϖ for any Ψ = [[Z, N], [N', W]] ⪰ 0 (quadrature),
    and with the Wirtinger choice of (Z, N) the bound at length 1 is the Wirtinger bound's −Ω₀'WΩ₀ − 3Ω₁'WΩ₁."""
    rng = np.random.default_rng(seed)
    n = 2
    x, dx = _random_curve(rng, n)
    a, b = sorted(rng.uniform(-2, 2, size=2))
    t, wq = npleg.leggauss(200)
    s, wq = a + (b - a) * (t + 1) / 2, wq * (b - a) / 2
    G = rng.normal(size=(7 * n, 7 * n))
    Psi = G @ G.T
    Z, N, W = Psi[:6 * n, :6 * n], Psi[:6 * n, 6 * n:], Psi[6 * n:, 6 * n:]
    lhs = -np.sum(wq * np.einsum("si,ij,sj->s", dx(s), W, dx(s)))
    xb, xa = x(np.array([b]))[0], x(np.array([a]))[0]
    mean = np.sum(wq[:, None] * x(s), axis=0) / (b - a)
    varpi = np.concatenate([xb, xa, mean])
    p1, p2 = xb - xa, xb + xa - 2 * mean
    zbar = Z[:3 * n, :3 * n] + Z[3 * n:, 3 * n:] / 3
    rhs = (b - a) * varpi @ zbar @ varpi + 2 * varpi @ (N[:3 * n] @ p1 + N[3 * n:] @ p2)
    assert lhs <= rhs + 1e-9 * (1 + abs(rhs)), (lhs, rhs)
    Zw, Nw = wirtinger_choice(W, 0.0)
    bound = (b - a) * varpi @ (Zw[:3 * n, :3 * n] + Zw[3 * n:, 3 * n:] / 3) @ varpi
    bound += 2 * varpi @ (Nw[:3 * n] @ p1 + Nw[3 * n:] @ p2)
    wirt = (b - a - 2) * (p1 @ W @ p1 + 3 * p2 @ W @ p2)
    np.testing.assert_allclose(bound, wirt, rtol=1e-9, atol=1e-9)
    assert lhs <= -(p1 @ W @ p1 + 3 * p2 @ W @ p2) / (b - a) * (1 - 1e-12) + 1e-12  # Wirtinger itself


@pytest.mark.parametrize("two", [False, True])
def test_builder_against_bessel_legendre_affine_and_backends_agree(two):
    """With the Wirtinger choice on both pieces, Φ(α) − (Wirtinger's Φ at X = 0)(α) = (α − 1)η_a'S̃η_a − α η_b'S̃η_b
    (the bounds (α − 2)·, (−1 − α)· against Wirtinger's −1·); Φ is affine in α (and ḣ); NumPy, exact, JAX agree."""
    rng = np.random.default_rng(3 + two)
    n = 2
    v, F = _rand_vertex(rng, n), rng.normal(size=(1, 2))
    cond = get_condition("free-matrix", d=0.4, d_min=-0.3 if two else None)
    lk = _rand_lk(rng, cond, n)
    lk["Za"], lk["Na"] = wirtinger_choice(lk["S"], 0.0)
    lk["Zb"], lk["Nb"] = lk["Za"], lk["Na"]
    corner = "d" if two else None
    coef = cond.coefficients(0.6, 0.4, NUMPY)
    lay = _Layout(1, n, 1, 2, two)
    Ha, Hb = (np.vstack(piece_omegas(lay, 1, p)) for p in ("a", "b"))
    St = s_tilde(1, lk["S"], NUMPY)
    for alpha in (0.0, 0.35, 1.0):
        M = cond.matrix(v, F, lk, coef, 1.7, alpha, corner)
        W = bl_matrix(v, F, dict(lk, X=np.zeros((2 * n, 2 * n))), coef, 1.7, alpha, 1, True, corner=corner)
        want = W + (alpha - 1) * Ha.T @ St @ Ha - alpha * Hb.T @ St @ Hb
        np.testing.assert_allclose(M, want, rtol=1e-11, atol=1e-9)
    lk = _rand_lk(rng, cond, n)  # generic free matrices: affine in α between the corners
    M0, M1, Mh = (cond.matrix(v, F, lk, coef, 1.7, a, corner) for a in (0, 1, 0.35))
    np.testing.assert_allclose(Mh, 0.65 * M0 + 0.35 * M1, rtol=1e-11, atol=1e-9)
    np.testing.assert_allclose(fmb_terms(lay, 0.35, lk), 0.65 * fmb_terms(lay, 0, lk) + 0.35 * fmb_terms(lay, 1, lk),
                               rtol=1e-12, atol=1e-10)
    blocks = cond.negative(v, F, lk, coef, 1.7)
    assert len(blocks) == (4 if two else 2)
    vx = type(v)(*(_frac(X) for X in v))
    Mx = cond.negative(vx, _frac(F), {k: _frac(X) for k, X in lk.items()}, cond.coefficients(0.6, 0.4, EXACT),
                       _frac(np.array(1.7))[()], ops=EXACT)
    Mj = cond.negative(v, F, lk, coef, 1.7, ops=jax_ops())
    for (_, Mf), (_, X), (_, J) in zip(blocks, Mx, Mj):
        np.testing.assert_allclose(np.array(X, dtype=float), Mf, rtol=1e-12, atol=1e-10)
        np.testing.assert_allclose(np.asarray(J), Mf, rtol=1e-10, atol=1e-9)


# ---------------------------------------------------------------------------------------------
# the benchmark A = diag(−2, −0.9), A_h = [[−1, 0], [−1, −1]] (benchmarks/bl_benchmark.py)


def _bench_plant():
    z = lambda r, c: np.zeros((r, c))
    return make_system(A=np.diag([-2.0, -0.9]), Ah=np.array([[-1.0, 0.0], [-1.0, -1.0]]), Bw=z(2, 1), Bu=z(2, 1),
                       Cz=z(1, 2), Du=z(1, 1), Dzw=z(1, 1), Cy=z(1, 2), Dyw=z(1, 1))


def _certify(cond, h, d, d_min):
    """The benchmark's stability certificate (feasibility at γ = 1), or None; a solver failure counts as none."""
    try:
        r = analyze(_bench_plant(), np.zeros((1, 1)), h, d, gamma=1.0, condition=cond, chain=CLARABEL, d_min=d_min)
    except cp.error.SolverError:
        return None
    return r.certificate if r.certified else None


# Any delay rate at 2.145: the largest h_max free-matrix certifies here is 2.1807 by bisection, wirtinger's
# 2.1113 (benchmarks/bl_benchmark.py, docs/certificate-conditions.md): 1.6 % inside one, 1.6 % beyond the other.
H_ANY = 2.145


@pytest.fixture(scope="module")
def fm_any():
    cert = _certify("free-matrix", H_ANY, None, None)
    assert cert is not None, f"free-matrix did not certify the benchmark at h_max {H_ANY} (any rate)"
    return cert


def test_any_rate_beyond_wirtinger(fm_any):
    assert fm_any.condition == "free-matrix" and fm_any.d is None
    assert _certify("wirtinger", H_ANY, None, None) is None


def test_verifier_round_trip_and_tampering_refused(fm_any):
    s = _bench_plant()
    data = json.loads(json.dumps(fm_any.to_dict()))
    assert data["condition"] == "free-matrix" and np.shape(data["Za"]) == (12, 12) and np.shape(data["Na"]) == (12, 2)
    assert np.shape(data["P"]) == (4, 4) and "X" not in data
    rep = verify(s, from_dict(data))
    assert rep.certified and {"Psi_a", "Psi_b", "Omega(alpha=0)[1]", "Omega(alpha=1)[1]"} <= set(rep.margins)
    for key, scale in (("S", -1.0), ("Na", 50.0), ("Zb", 0.0), ("P", -1.0)):
        bad = dict(data, **{key: (scale * np.asarray(data[key])).tolist()})
        assert not verify(s, from_dict(bad)).certified, key
    assert not verify(s, from_dict(dict(data, h_max=2 * H_ANY))).certified
    missing = {k: v for k, v in data.items() if k != "Zb"}
    with pytest.raises(InputError, match="Zb"):
        verify(s, from_dict(missing))


def test_two_sided_beyond_wirtinger_at_rate_08():
    """|ḣ| ≤ 0.8 at 2.175: free-matrix's own bisection 2.2128, wirtinger's 2.1377 (1.7 % / 1.7 % either side)."""
    cert = _certify("free-matrix", 2.175, 0.8, -0.8)
    assert cert is not None and cert.d_min == -0.8
    rep = verify(_bench_plant(), from_dict(json.loads(json.dumps(cert.to_dict()))))
    assert rep.certified and "Omega(alpha=1,hdot=d_min)[1]" in rep.margins
    assert _certify("wirtinger", 2.175, 0.8, -0.8) is None


def test_paper_certificates_embed():
    """Theorem 1 → free-matrix one-sided and two-sided, with no solver: the exact verifier accepts both."""
    s = load_system("paper:2")
    F = np.array([[-11.051296232686914, 0.9633505665947336]])
    th = analyze(s, F, 0.51, 0.3, chain=CLARABEL)
    assert th.certified
    for cond in (get_condition("free-matrix", d=0.3), get_condition("free-matrix", d=0.3, d_min=-0.3)):
        emb = embed_certificate(s, th.certificate, cond)
        assert emb is not None and emb[1].certified and emb[0].gamma == th.certificate.gamma, cond.label
        assert emb[0].extra["embedding"]["from"] == "theorem1"
    wirt = analyze(s, F, 0.51, 0.3, condition="wirtinger", chain=CLARABEL)
    assert wirt.certified and embed_certificate(s, wirt.certificate, get_condition("free-matrix", d=0.3)) is None


def test_design_under_free_matrix():
    """Example 2 (SOF), any rate, h_max 0.51, warm-started from a Corollary 1 certificate: the design's
    certificate is exactly verified and its γ is no worse than the embedded start's."""
    s = load_system("paper:2")
    co = analyze(s, np.array([[-11.051296232686914, 0.9633505665947336]]), 0.51, chain=CLARABEL)
    assert co.certified
    r = design(s, 0.51, condition="free-matrix", warm_start=co.certificate, explore=False, max_iter=2)
    assert r.certified and r.certificate.condition == "free-matrix"
    assert verify(s, from_dict(json.loads(json.dumps(r.certificate.to_dict())))).certified
    assert r.gamma <= co.gamma * (1 + 1e-9)


def test_chosen_by_name_in_the_cli_and_sweep_specs(cli, tmp_path):
    """``--condition free-matrix`` (analyze, then verify of its file) and ``condition = "free-matrix"`` with a
    two-sided ``d_min`` in a sweep spec."""
    out = tmp_path / "c.json"
    F = [[-11.051296232686914, 0.9633505665947336]]
    code, stdout, _ = cli("analyze", "paper:2", "--gain", json.dumps(F), "--hmax", "0.51", "--condition", "free-matrix",
                          "--no-sim-bound", "--json", "--out", out)
    res = json.loads(stdout)
    assert code == 0 and res["certified"] and res["condition"] == "free-matrix"
    cert = json.loads(out.read_text())
    assert cert["condition"] == "free-matrix" and np.shape(cert["Zb"]) == (12, 12) and cert["d"] is None
    code, _, _ = cli("verify", "paper:2", out)
    assert code == 0
    from jaxdelay.sweep import spec_from_dict

    spec = spec_from_dict({"system": "paper:2", "gain": F, "condition": "free-matrix", "d_min": "-d",
                           "grid": {"h_max": [0.51], "gamma": [2.0], "d": [0.3]}})
    cond = spec.condition_at(0.3)
    assert spec.condition == "free-matrix" and cond.name == "free-matrix" and cond.d_min == -0.3 and cond.two_sided


def test_too_large_an_sdp_is_refused_before_it_is_built():
    """free-matrix's unknowns grow as 36n²: on a 60-state plant its conic data need far more memory than any
    machine has, and analyze refuses at once, naming the condition (as for a high Bessel–Legendre order)."""
    rng = np.random.default_rng(0)
    n = 60
    A = rng.normal(size=(n, n)) - 12 * np.eye(n)
    s = make_system(A=A, Ah=0.1 * rng.normal(size=(n, n)), Bw=np.ones((n, 1)), Bu=np.ones((n, 1)), Cz=np.ones((1, n)),
                    Cy=np.ones((1, n)))
    with pytest.raises(InputError, match="free-matrix on this plant is an SDP of .* smaller condition"):
        analyze(s, np.zeros((1, 1)), 0.3, 0.3, condition="free-matrix", d_min=-0.3)


def test_the_size_check_takes_a_search_for_the_largest_h_max():
    """`design --largest-hmax` without --hmax sizes the SDP with h_max None (an internal error once)."""
    from jaxdelay.lmi._conic import check_sdp_size, data_size

    plant = load_system("paper:2")
    for d in (None, 0.5):
        cond = get_condition("free-matrix", d=d)
        check_sdp_size(plant, cond, None, d)
        assert data_size(plant, cond, 1.0, d) == data_size(plant, cond, 3.0, d)   # the size ignores h_max's value
