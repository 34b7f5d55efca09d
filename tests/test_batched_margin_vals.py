"""delay_margin from the pencil's eigenvalues without vectors (VALS_MIN_N ≤ n < SWEEP_MIN_N): a closed form,
the eigenvector path it stands in for, and the fallback to that path."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxdelay.batched import _margin as Mg
from jaxdelay.batched import delay_margin

from test_batched_margin_sweep import agree, random_systems, rotated_scalars, scalar_margin


def both(A, Ah, cap=None):
    """(margin, ω, confirmed, conclusive) of the eigenvalue path and (margin, ω, confirmed) of the vector path."""
    A, Ah = jnp.asarray(A), jnp.asarray(Ah)
    n = A.shape[-1]
    cap = min(Mg.VALS_CAP, n * n) if cap is None else cap
    vals = Mg._vals_batched(A, Ah, Mg.DEFAULT_NEWTON, cap, Mg._default_chunk(n))
    vecs = Mg._margin_batched(A, Ah, Mg.DEFAULT_NEWTON, Mg._default_chunk(n))
    return [np.asarray(x) for x in vals], [np.asarray(x) for x in vecs]


def mirrored(n=8, seed=9):
    """Q diag(a) Qᵀ, Q diag(b) Qᵀ with b₀ = b₁: at cos θ = −(a₀ + a₁)/(2b₀) the eigenvalues a₀ + z b₀ and
    a₁ + z b₁ of A + zA_h are mirror images across the imaginary axis, a spurious real negative
    eigenvalue of the pencil; a₀ crosses (|b₀| > |a₀|), a₁ does not, the rest are far from crossing."""
    rng = np.random.default_rng(seed)
    a = np.concatenate([[-1.0, -1.4], -rng.uniform(1.0, 2.0, n - 2)])
    b = np.concatenate([[-1.3, -1.3], rng.uniform(-0.5, 0.5, n - 2)])
    Q = np.linalg.qr(rng.normal(size=(n, n)))[0]
    return Q @ np.diag(a) @ Q.T, Q @ np.diag(b) @ Q.T, min(scalar_margin(x, y) for x, y in zip(a, b))


@pytest.fixture(scope="module")
def n8():
    A, Ah, ref = rotated_scalars(8, 6, seed=3)
    MA, MAh, mref = mirrored()
    RA, RAh = random_systems(8, 24, seed=4)
    RAh = RAh * np.where(np.arange(24) % 2, 1.0, 2.0)[:, None, None]     # more crossings
    A, Ah = np.concatenate([A, MA[None], RA]), np.concatenate([Ah, MAh[None], RAh])
    A[-2, 1, 2] = np.nan                                                # not finite
    A[-1] += 5.0 * np.eye(8)                                            # A + A_h not Hurwitz: margin 0
    public = [np.asarray(x) for x in delay_margin(A, Ah, return_details=True)]
    return A, Ah, np.append(ref, mref), public, both(A, Ah)


def test_closed_form(n8):
    A, Ah, ref, (m, w, ok), _ = n8
    assert Mg.VALS_MIN_N <= 8 < Mg.SWEEP_MIN_N       # the public call takes the eigenvalue path
    assert np.isfinite(ref).sum() >= 5
    np.testing.assert_allclose(m[:7], ref, rtol=1e-10)
    assert np.isnan(m[-2]) and not ok[-2] and m[-1] == 0 and ok[-1]


def test_spurious_pair_rejected(n8):
    A, Ah, ref, (m, w, ok), _ = n8
    lam = np.linalg.eigvals(np.asarray(jax.jit(Mg.pencil)(jnp.asarray(A[6]), jnp.asarray(Ah[6]))))
    real_neg = (lam.real < 0) & (np.abs(lam.imag) <= Mg.REAL_TOL * np.abs(lam))
    assert real_neg.sum() >= 2                        # the crossing of a₀ and the mirrored pair (a double one)
    wc, hc, okc, few = (np.asarray(x) for x in jax.jit(Mg._candidates_vals, static_argnums=3)(
        jnp.asarray(A[6]), jnp.asarray(Ah[6]), jnp.asarray(lam), 8))
    assert few and okc.sum() == 1                     # the mirrored pair rejected, the crossing kept
    np.testing.assert_allclose(hc[okc], ref[6], rtol=1e-8)


def test_agrees_with_vector_path(n8):
    A, Ah, _, (um, uw, uok), ((m, w, ok, good), (pm, pw, pok)) = n8
    assert good.all()
    for x, y in ((m, pm), (um, pm)):
        assert np.all(agree(x, y, 1e-10))
    assert np.all(agree(w, pw, 1e-8)) and np.array_equal(ok, pok) and np.array_equal(uok, pok)
    assert np.isinf(pm).any() and (np.isfinite(pm) & (pm > 0)).sum() >= 10   # every kind of answer


def test_fallback_to_vectors(n8):
    A, Ah, _, _, (_, (pm, pw, pok)) = n8
    old = Mg.VALS_CAP
    try:
        Mg.VALS_CAP = 1                               # more than one real negative eigenvalue: not conclusive
        good = np.asarray(Mg._vals_batched(jnp.asarray(A), jnp.asarray(Ah), Mg.DEFAULT_NEWTON, 1,
                                           Mg._default_chunk(8))[3])
        m, w, ok = (np.asarray(x) for x in delay_margin(A, Ah, return_details=True))
    finally:
        Mg.VALS_CAP = old
    assert (~good).sum() >= 3
    assert np.all(agree(m, pm, 1e-10)) and np.all(agree(w, pw, 1e-8)) and np.array_equal(ok, pok)


@pytest.mark.slow
@pytest.mark.parametrize("n", [8, 10, 11])
def test_agrees_with_vector_path_many(n):
    for A, Ah in (random_systems(n, 150, seed=5), random_systems(n, 100, seed=8),
                  rotated_scalars(n, 50, seed=6)[:2]):
        if len(A) == 100:
            Ah = 2.0 * Ah
        (m, w, ok, good), (pm, pw, pok) = both(A, Ah)
        assert good.mean() > 0.9
        g = good
        assert np.all(agree(m[g], pm[g], 1e-10)) and np.all(agree(w[g], pw[g], 1e-8))
        assert np.array_equal(ok[g], pok[g])
