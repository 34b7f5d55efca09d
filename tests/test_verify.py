"""The exact verifier: accepts solver output, rejects perturbed certificates, decides definiteness exactly."""
import json
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest

from jaxdelay import load_system
from jaxdelay.certificate import load_certificate, save_certificate, from_dict as cert_from_dict
from jaxdelay.errors import InputError
from jaxdelay.lmi.analysis import analyze
from jaxdelay.verification import _frac, exact_positive_definite, verify

CERTS = Path(__file__).resolve().parents[1] / "jaxdelay" / "data" / "certificates"


def ldl_pd_reference(M):
    """Independent exact reference: Gaussian elimination on Fractions (no integer scaling, full matrix)."""
    A = [[Fraction(x) for x in row] for row in M]
    k = len(A)
    for p in range(k):
        if A[p][p] <= 0:
            return False
        for i in range(p + 1, k):
            f = A[i][p] / A[p][p]
            for j in range(p, k):
                A[i][j] -= f * A[p][j]
    return True


def hilbert(k):
    return np.array([[Fraction(1, i + j + 1) for j in range(k)] for i in range(k)], dtype=object)


def test_exact_pd_on_hilbert_where_floats_fail():
    H = hilbert(13)  # PD, but λ_min ≈ 1e-18: floating-point Cholesky cannot tell
    assert exact_positive_definite(H) and ldl_pd_reference(H)
    with pytest.raises(np.linalg.LinAlgError):
        np.linalg.cholesky(np.array(H, dtype=float) - 1e-15 * np.eye(13))
    Hm = H.copy()
    Hm[12, 12] -= Fraction(1, 10 ** 17)  # pushes the last leading minor below zero
    assert exact_positive_definite(Hm) == ldl_pd_reference(Hm)


@pytest.mark.parametrize("seed", range(20))
def test_exact_pd_matches_reference_near_boundary(seed):
    rng = np.random.default_rng(seed)
    k = int(rng.integers(2, 9))
    X = rng.normal(size=(k, k))
    M = X @ X.T
    M = M - (np.linalg.eigvalsh(M)[0] + rng.choice([-1, 1]) * 1e-9) * np.eye(k)
    Mx = _frac(M)
    assert exact_positive_definite(Mx) == ldl_pd_reference(Mx)


@pytest.fixture(scope="module")
def ex3():
    s = load_system("paper:3")
    r = analyze(s, np.array([[-0.3704, -1.2470]]), 0.5)
    assert r.certified
    return s, r.certificate


def test_accepts_solver_output_and_survives_json(ex3, tmp_path):
    s, cert = ex3
    rep = verify(s, cert)
    assert rep.certified and rep.reasons == [] and rep.vertex_certified
    assert all(v > 0 for v in rep.margins.values())
    p = save_certificate(cert, tmp_path / "c.json")
    again = load_certificate(p)
    assert verify(s, again).certified
    for k in "PRS":
        np.testing.assert_array_equal(getattr(again, k), getattr(cert, k))


def _replace(cert, **kw):
    d = cert.to_dict()
    d.update(kw)
    return cert_from_dict(json.loads(json.dumps(d)))


def test_rejects_lowered_gamma(ex3):
    s, cert = ex3
    rep = verify(s, _replace(cert, gamma=cert.gamma * 0.99))
    assert not rep.certified and any("Ω at vertex 1" in r for r in rep.reasons)


def test_rejects_raised_hmax(ex3):
    s, cert = ex3
    assert not verify(s, _replace(cert, h_max=cert.h_max * 2)).certified


def test_rejects_indefinite_P(ex3):
    s, cert = ex3
    w, V = np.linalg.eigh(cert.P)
    P = cert.P - 2 * w[0] * np.outer(V[:, 0], V[:, 0])
    rep = verify(s, _replace(cert, P=P.tolist()))
    assert not rep.certified and any(r.startswith("P is not positive definite") for r in rep.reasons)


def test_rejects_wrong_shapes_with_reason(ex3):
    s, cert = ex3
    rep = verify(load_system("paper:2"), cert)
    assert not rep.certified and ("order 2" in rep.reasons[0] or "plant needs" in rep.reasons[0])


def test_tiny_margin_decided_exactly(ex3):
    """A certificate pushed onto the boundary (γ at the float-rounded optimum) is decided by exact arithmetic."""
    s, cert = ex3
    lo, hi = cert.gamma * 0.999, cert.gamma
    for _ in range(60):  # bisection on γ with the exact verifier as the oracle
        mid = 0.5 * (lo + hi)
        if verify(s, _replace(cert, gamma=mid)).certified:
            hi = mid
        else:
            lo = mid
    assert verify(s, _replace(cert, gamma=hi)).certified and not verify(s, _replace(cert, gamma=lo)).certified
    assert hi - lo <= 4 * np.spacing(hi)


@pytest.mark.parametrize("name, expect", [
    ("paper1_sof", "Q is not positive definite"),
    ("paper1_dof", "Ω at vertex 2"),
    ("paper2_sof", "Ω at vertex 1"),
    ("paper2_dof", "Ω at vertex 1"),
    ("paper3_sof", "Ω at vertex 1"),
    ("paper3_dof", "Ω at vertex 1"),
])
def test_papers_printed_certificates_do_not_verify(name, expect):
    """The printed (rounded) certificates of Section 6 fail; the reasons are recorded in the README."""
    cert = load_certificate(CERTS / f"{name}.json")
    rep = verify(load_system(f"paper:{name[5]}"), cert)
    assert not rep.certified and any(expect in r for r in rep.reasons)


def test_certificate_file_errors(tmp_path):
    p = tmp_path / "bad.json"
    p.write_text('{"condition": "corollary1", "h_max": 0.5')
    with pytest.raises(InputError, match="not valid JSON"):
        load_certificate(p)
    base = json.loads((CERTS / "paper3_sof.json").read_text())
    for field, value, frag in [("condition", "theorem9", "condition"), ("h_max", -1, "h_max"), ("gamma", "x", "gamma"),
                               ("P", [[1, 2], [3]], "P"), ("Q", [[1.0]], "Q must be null"), ("d", 0.5, "d must be null"),
                               ("controller", {"kind": "pid"}, "controller")]:
        bad = dict(base, **{field: value})
        p.write_text(json.dumps(bad))
        with pytest.raises(InputError) as e:
            load_certificate(p)
        assert str(p) in str(e.value) and frag in str(e.value)


def test_exact_positive_definite_agrees_with_a_fraction_elimination_on_the_boundary():
    """The GMP-backed Bareiss test (mpq/mpz) decides as plain Fraction elimination does, on
    matrices within a few ulps of singular (PD and not PD), with tiny and huge entries."""
    rng = np.random.default_rng(11)
    seen = {True: 0, False: 0}
    for k in range(120):
        n = int(rng.integers(1, 7))
        X = rng.normal(size=(n, n)) * 10.0 ** rng.integers(-150, 150)
        M = X @ X.T
        w, V = np.linalg.eigh(M)
        w[0] = w[-1] * rng.choice([-1e-15, 1e-15, 0.0, 3e-16])     # at the edge of definiteness
        M = (V * w) @ V.T
        M = 0.5 * (M + M.T)
        ref = ldl_pd_reference(M)
        assert exact_positive_definite(M) == ref, k
        seen[ref] += 1
    assert seen[True] > 10 and seen[False] > 10   # both answers exercised


def test_a_vertex_rejected_in_floats_builds_no_exact_blocks(monkeypatch):
    """The exact blocks (the verifier's costly part) are built only at vertices whose float margins
    pass: a certificate claiming half its γ is rejected with no exact evaluation of Ω, an honest one
    evaluates Ω exactly at every vertex."""
    import dataclasses
    from jaxdelay.lmi.conditions import EXACT
    from jaxdelay.lmi.conditions.paper import PaperCondition

    s = load_system("paper:3")
    cert = analyze(s, np.array([[-0.3704, -1.2470]]), 0.5).certificate
    exact_calls = []
    real = PaperCondition.negative

    def counting(self, v, F, lk, coef, g2, ops):
        if ops is EXACT:
            exact_calls.append(1)
        return real(self, v, F, lk, coef, g2, ops=ops)

    monkeypatch.setattr(PaperCondition, "negative", counting)
    assert verify(s, cert).certified and len(exact_calls) == s.n_vertices
    exact_calls.clear()
    rep = verify(s, dataclasses.replace(cert, gamma=cert.gamma * 0.5))
    assert not rep.certified and not exact_calls and any("not negative definite" in r for r in rep.reasons)
