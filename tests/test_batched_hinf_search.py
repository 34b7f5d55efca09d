"""hinf_norm's secant search (n ≥ REFINE_MIN_N): closed forms, and the zoom it replaces on random systems."""
import numpy as np
import pytest

from jaxdelay.batched import _hinf as H
from jaxdelay.batched import hinf_norm
from jaxdelay.batched._roots import DEFAULT_NEWTON, _rightmost


def resonance(zeta, wn, n=6, h=0.7):
    """A lightly damped second-order mode ω_n²/(s² + 2ζω_n s + ω_n²) from w to z, beside n − 2 delayed
    states that w and z do not see: ‖G‖∞ = 1/(2ζ√(1 − ζ²)) at ω = ω_n √(1 − 2ζ²)."""
    A = -np.eye(n)
    A[:2, :2] = [[0.0, 1.0], [-wn ** 2, -2 * zeta * wn]]
    Ah = np.zeros((n, n))
    Ah[2:, 2:] = 0.4 * np.eye(n - 2) + 0.1 * np.eye(n - 2, k=1)
    B, C = np.zeros((n, 1)), np.zeros((1, n))
    B[1, 0], C[0, 0] = wn ** 2, 1.0
    return A, Ah, B, C, np.zeros((1, 1)), h


def delayed_chain(a, c, n=6, h=1.3):
    """ẋ₁ = −a x₁ + c x₁(t − h) + w (a > c > 0) and a chain of stable states behind it: |jω + a − c e^{−jωh}|
    ≥ |jω + a| − c ≥ a − c, so ‖G‖∞ = 1/(a − c), at ω = 0."""
    A = -2.0 * np.eye(n) + 0.5 * np.eye(n, k=-1)
    A[0, :] = 0.0
    A[0, 0] = -a
    Ah = np.zeros((n, n))
    Ah[0, 0] = c
    Ah[1:, 1:] = 0.3 * np.eye(n - 1)
    B, C = np.zeros((n, 1)), np.zeros((1, n))
    B[0, 0], C[0, 0] = 1.0, 1.0
    return A, Ah, B, C, np.zeros((1, 1)), h


def random_systems(n, k, q=1, r=1, seed=0):
    """The bench's family (A = G/√n − 1.2 I, A_h = 0.5 G′/√n), some with a sharper resonance added."""
    rng = np.random.default_rng(seed + 100 * n)
    A = rng.normal(size=(k, n, n)) / np.sqrt(n) - 1.2 * np.eye(n)
    Ah = 0.5 * rng.normal(size=(k, n, n)) / np.sqrt(n)
    sharp = rng.uniform(size=k) < 0.3
    A[sharp, 0, 1], A[sharp, 1, 0], A[sharp, 0, 0], A[sharp, 1, 1] = 2.0, -2.0, -0.05, -0.05
    B, C = rng.normal(size=(k, n, q)), rng.normal(size=(k, r, n))
    D = 0.1 * rng.normal(size=(k, r, q))
    return A, Ah, B, C, D, rng.uniform(0.1, 1.0, k)


def search_and_zoom(A, Ah, B, C, D, h):
    """The secant search and the zoom on the same roots and grid: (search, settled, zoom) norms."""
    args = H._prepare(A, Ah, B, C, D, h)
    roots = _rightmost(args[0], args[1], args[5], H.ROOTS, None, DEFAULT_NEWTON, 1)[0]
    g, _, _, ok = H._refined_batched(*args, roots, H.GRID, H.CANDIDATES)
    z = H._hinf_batched(*args, roots, H.GRID, H.CANDIDATES, H.ROUNDS, H.ZOOM)[0]
    return np.asarray(g), np.asarray(ok), np.asarray(z)


def check_against_zoom(g, ok, z):
    stable = np.isfinite(z)
    assert stable.sum() >= 0.3 * len(z)
    np.testing.assert_array_equal(np.isfinite(g), stable)
    assert ok[stable].mean() > 0.9                       # the zoom is the exception
    s = stable & ok
    # the same peak to 1e-8, or a higher one (every value is σ_max at some frequency: higher is closer)
    assert np.all(g[s] >= z[s] * (1 - 1e-8)), np.max(1 - g[s] / z[s])
    assert np.all(g[s] <= z[s] * (1 + 1e-8)), np.max(g[s] / z[s] - 1)


ZETA, WN = np.array([0.3, 0.05, 0.01, 0.002]), np.array([1.0, 3.0, 0.5, 7.0])
CHAIN = ((1.0, 0.5), (2.0, 1.9), (0.3, 0.1))


@pytest.fixture(scope="module")
def batch():
    """The closed-form systems and 33 random ones of order 6 in one batch (one compiled shape)."""
    cases = [resonance(z, w) for z, w in zip(ZETA, WN)] + [delayed_chain(a, c) for a, c in CHAIN]
    closed = [np.stack([np.asarray(c[i], float) for c in cases]) for i in range(6)]
    rand = random_systems(6, 33)
    args = [np.concatenate([x, y]) for x, y in zip(closed, rand)]
    g, _, w = (np.asarray(x) for x in hinf_norm(*args, return_details=True))
    return args, g, w, search_and_zoom(*args)


def test_closed_forms(batch):
    _, g, w, _ = batch
    ref = np.concatenate([1 / (2 * ZETA * np.sqrt(1 - ZETA ** 2)), [1 / (a - c) for a, c in CHAIN]])
    np.testing.assert_allclose(g[:7], ref, rtol=1e-10)
    np.testing.assert_allclose(w[:4], WN * np.sqrt(1 - 2 * ZETA ** 2), rtol=1e-6)
    np.testing.assert_array_equal(w[4:7], 0.0)


def test_search_agrees_with_zoom(batch):
    check_against_zoom(*batch[3])


def test_public_norm_is_the_search_or_else_the_zoom(batch):
    _, out, _, (g, ok, z) = batch
    np.testing.assert_array_equal(out[~ok], z[~ok])
    np.testing.assert_array_equal(out[ok], g[ok])


@pytest.mark.slow
@pytest.mark.parametrize("n", [2, 3, 4, 6, 8, 12, 16])
def test_search_agrees_with_zoom_many(n):
    for q, r, seed in ((1, 1, 11), (2, 3, 12), (3, 2, 13)):
        check_against_zoom(*search_and_zoom(*random_systems(n, 60, q, r, seed)))
