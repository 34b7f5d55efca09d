"""delay_margin's θ-sweep (n ≥ SWEEP_MIN_N): a closed form, and the pencil it stands in for on random systems."""
import jax.numpy as jnp
import numpy as np
import pytest

from jaxdelay.batched import _margin as Mg
from jaxdelay.batched import delay_margin


def scalar_margin(a, b):
    """ẋ = a x + b x(t − h) with a + b < 0: a root jω needs |b| > |a|, ω = √(b² − a²), h = acos(−a/b)/ω."""
    if abs(b) <= abs(a):
        return np.inf
    return np.arccos(-a / b) / np.sqrt(b * b - a * a)


def rotated_scalars(n, k, seed=0):
    """k systems Q diag(a) Qᵀ, Q diag(b) Qᵀ (Q orthogonal, random): the margin is the smallest scalar one."""
    rng = np.random.default_rng(seed)
    A, Ah, ref = [], [], []
    for _ in range(k):
        a = -rng.uniform(0.2, 2.0, n)
        b = rng.uniform(-3.0, 1.0, n) * np.where(rng.uniform(size=n) < 0.5, 1.0, 0.3)
        b = np.where(a + b < 0, b, -0.5 * a)
        Q = np.linalg.qr(rng.normal(size=(n, n)))[0]
        A.append(Q @ np.diag(a) @ Q.T)
        Ah.append(Q @ np.diag(b) @ Q.T)
        ref.append(min(scalar_margin(x, y) for x, y in zip(a, b)))
    return np.array(A), np.array(Ah), np.array(ref)


def random_systems(n, k, seed=0):
    """The bench's family: A = G/√n − 1.2 I, A_h = 0.5 G′/√n (most have a finite or no crossing)."""
    rng = np.random.default_rng(seed + 1000 * n)
    return (rng.normal(size=(k, n, n)) / np.sqrt(n) - 1.2 * np.eye(n), 0.5 * rng.normal(size=(k, n, n)) / np.sqrt(n))


def sweep_and_pencil(A, Ah):
    A, Ah = jnp.asarray(A), jnp.asarray(Ah)
    n = A.shape[-1]
    chunk = Mg.chunk_size(16 * (Mg.SWEEP + 1) * n * n * (6 + Mg.SWEEP_SUB))
    m, w, good = (np.asarray(x) for x in Mg._sweep_batched(A, Ah, Mg.DEFAULT_NEWTON, Mg.SWEEP, chunk))
    pm, pw, pok = (np.asarray(x) for x in Mg._margin_batched(A, Ah, Mg.DEFAULT_NEWTON, Mg._default_chunk(n)))
    return (m, w, good), (pm, pw, pok)


def agree(x, y, rtol):
    with np.errstate(invalid="ignore"):
        same = (x == y) | (np.abs(x - y) <= rtol * np.abs(y))
    return same | (np.isnan(x) & np.isnan(y))


@pytest.fixture(scope="module")
def n12():
    A, Ah, ref = rotated_scalars(12, 6)
    RA, RAh = random_systems(12, 18)
    A, Ah = np.concatenate([A, RA]), np.concatenate([Ah, RAh])
    return A, Ah, ref, sweep_and_pencil(A, Ah), np.asarray(delay_margin(A, Ah))


def test_closed_form(n12):
    _, _, ref, ((m, w, good), _), public = n12
    assert np.isfinite(ref).sum() >= 4
    np.testing.assert_allclose(public[:6], ref, rtol=1e-10)
    np.testing.assert_allclose(m[:6][good[:6]], ref[good[:6]], rtol=1e-10)
    assert good[:6].sum() >= 4


def test_sweep_agrees_with_pencil(n12):
    _, _, _, ((m, w, good), (pm, pw, pok)), public = n12
    assert good.mean() > 0.8
    assert np.all(agree(m[good], pm[good], 1e-10))
    assert np.all(agree(w[good], pw[good], 1e-8))
    assert np.all(agree(public, pm, 1e-10))                # the pencil where the sweep did not decide
    assert (pm == 0).any() and np.isinf(pm).any() and (np.isfinite(pm) & (pm > 0)).any()   # every kind of answer


@pytest.mark.slow
@pytest.mark.parametrize("n", [12, 16])
def test_sweep_agrees_with_pencil_many(n):
    for A, Ah in (random_systems(n, 150, seed=5), rotated_scalars(n, 50, seed=6)[:2]):
        (m, w, good), (pm, pw, _) = sweep_and_pencil(A, Ah)
        assert good.mean() > 0.8
        assert np.all(agree(m[good], pm[good], 1e-10))
        assert np.all(agree(w[good], pw[good], 1e-8))
