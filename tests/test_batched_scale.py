"""Issue 28: the batched functions at larger n (per-system collocation size, the O(n⁴) crossing
pencil, simulate's memory refusal). References are independent NumPy computations."""
from __future__ import annotations

import numpy as np
import pytest

from jaxdelay.batched import delay_margin, rightmost_roots, simulate, spectral_abscissa
from jaxdelay.batched import _margin


def _cheb(N):
    x = np.cos(np.pi * np.arange(N + 1) / N)
    c = np.hstack([2.0, np.ones(N - 1), 2.0]) * (-1.0) ** np.arange(N + 1)
    dX = x[:, None] - x[None, :]
    D = np.outer(c, 1.0 / c) / (dX + np.eye(N + 1))
    return D - np.diag(D.sum(axis=1))


def reference_abscissa(A, Ah, h, N=32, newton=8):
    """Rightmost root by a fine Chebyshev collocation (written here, N = 32) and Newton on det M."""
    n = A.shape[0]
    lower = (2.0 / h) * np.kron(_cheb(N)[1:], np.eye(n))
    top = np.hstack([A, np.zeros((n, n * (N - 1))), Ah])
    ev = np.linalg.eigvals(np.vstack([top, lower]))
    bound = np.linalg.norm(A, 2) + np.linalg.norm(Ah, 2) * np.exp(-ev.real * h)
    ev = ev[np.abs(ev) <= 1.02 * bound + 1e-8]
    s = ev[np.argmax(ev.real)]
    for _ in range(newton):
        e = np.exp(-s * h)
        M = s * np.eye(n) - A - Ah * e
        try:
            s = s - 1.0 / np.trace(np.linalg.solve(M, np.eye(n) + h * Ah * e))
        except np.linalg.LinAlgError:       # M(s) exactly singular: s is the root
            break
    return s.real


def test_per_system_nodes_match_fine_collocation():
    # a batch mixing small and large |s|·h: each system gets its own N, and is still exact
    rng = np.random.default_rng(5)
    n, K = 6, 6
    A = rng.normal(size=(K, n, n)) / np.sqrt(n) - 1.0 * np.eye(n)
    Ah = 0.5 * rng.normal(size=(K, n, n)) / np.sqrt(n)
    h = np.array([0.1, 0.2, 0.3, 1.5, 2.0, 2.5])
    A[-2:] *= 2.0                       # the hard ones: R = h(‖A‖ + ‖A_h‖ e^{−αh}) well above the others
    got = np.asarray(spectral_abscissa(A, Ah, h))
    want = np.array([reference_abscissa(A[i], Ah[i], h[i]) for i in range(K)])
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-8)


def test_more_roots_are_resolved_too():
    # rightmost_roots certifies all num roots, not only the first: compare with the fine collocation's
    rng = np.random.default_rng(8)
    n = 3
    A = rng.normal(size=(n, n)) - 1.5 * np.eye(n)
    Ah = rng.normal(size=(n, n))
    h = 1.0
    got = np.asarray(rightmost_roots(A, Ah, h, num=3))
    N = 48
    lower = (2.0 / h) * np.kron(_cheb(N)[1:], np.eye(n))
    ev = np.linalg.eigvals(np.vstack([np.hstack([A, np.zeros((n, n * (N - 1))), Ah]), lower]))
    ev = ev[np.argsort(-ev.real)][:12]
    for s in got:
        assert np.min(np.abs(ev - s)) < 1e-6, (s, ev)


@pytest.mark.parametrize("n", [9])
def test_gathered_pencil_equals_kronecker_projection(n):
    import jax.numpy as jnp

    rng = np.random.default_rng(n)
    P = rng.normal(size=(n, n))
    T = _margin.basis(n)[0]
    I = np.eye(n)
    for sign in (1.0, -1.0):
        want = T.T @ (np.kron(P, I) + sign * np.kron(I, P)) @ T
        np.testing.assert_allclose(np.asarray(_margin._projected(jnp.asarray(P), sign)), want, atol=1e-12)


def test_margin_above_gemm_size_is_a_crossing():
    # n = 9 takes the gathered pencil; at the margin a root sits on the imaginary axis, so the
    # abscissa (a second method: collocation + Newton) changes sign across it
    rng = np.random.default_rng(2)
    n = _margin.GEMM_MAX + 1
    A = 0.3 * rng.normal(size=(n, n)) / np.sqrt(n) - np.eye(n)      # near ẋ = −x − 2x(t − h): margin ≈ 1.21
    Ah = 0.3 * rng.normal(size=(n, n)) / np.sqrt(n) - 2.0 * np.eye(n)
    assert np.linalg.eigvals(A + Ah).real.max() < 0
    m = float(delay_margin(A, Ah))
    assert 0 < m < np.inf
    assert reference_abscissa(A, Ah, 0.98 * m) < 0 < reference_abscissa(A, Ah, 1.02 * m)


def test_simulate_refuses_over_budget_with_an_estimate():
    A = -np.eye(2)[None].repeat(4, 0)
    Z = np.zeros((4, 2, 2))
    B, C, D = np.ones((4, 2, 1)), np.ones((4, 1, 2)), np.zeros((4, 1, 1))
    w = np.ones((4, 100, 1))
    with pytest.raises(MemoryError, match=r"would need about .* GiB .*max_bytes"):
        simulate(A, Z, B, C, D, 0.1, w, 0.01, max_bytes=1000)
    out = simulate(A, Z, B, C, D, 0.1, w, 0.01, max_bytes=10 ** 7)
    assert out.z.shape == (4, 100, 1)


@pytest.mark.parametrize("path", ["counted", "grouped"])
def test_grouped_path_differentiates(path, monkeypatch):
    # jax.grad through the counted path (n ≥ CERT_MIN_N) and through the per-system grouping (n ≥ 6, the counted
    # path switched off) against central differences
    import jax

    from jaxdelay.batched import _roots

    if path == "grouped":
        monkeypatch.setattr(_roots, "CERT_MIN_N", 10**6)

    rng = np.random.default_rng(0)
    n = 6
    A = rng.normal(size=(1, n, n)) / np.sqrt(n) - np.eye(n)
    Ah = 0.5 * rng.normal(size=(1, n, n)) / np.sqrt(n)
    h = np.array([0.5])
    g = np.asarray(jax.grad(lambda A: spectral_abscissa(A, Ah, h).sum())(A))
    E = np.zeros_like(A)
    E[0, 2, 3] = 1e-6
    fd = (float(spectral_abscissa(A + E, Ah, h).sum()) - float(spectral_abscissa(A - E, Ah, h).sum())) / 2e-6
    assert abs(g[0, 2, 3] - fd) < 1e-7
