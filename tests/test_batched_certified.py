"""Issue 28: the certified abscissa path (a 3-interval collocation, Newton, and an argument-principle
count that no root lies right of the found one) against the full collocation path, Lambert W and an
independent NumPy count. The slow test runs a few hundred systems at n = 2–16 and prints the fallbacks."""
from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxdelay.batched import _roots, spectral_abscissa
from test_batched_roots import lambert_roots, roots_right_of
from test_batched_scale import reference_abscissa


def random_family(seed, count, n):
    """Seeded (A, A_h, h) of order n: stable and unstable, small and large h(‖A‖ + ‖A_h‖)."""
    rng = np.random.default_rng(seed)
    A = np.exp(rng.uniform(np.log(0.3), np.log(3.0), (count, 1, 1))) * rng.normal(size=(count, n, n)) / np.sqrt(n)
    A -= rng.uniform(-0.5, 2.5, (count, 1, 1)) * np.eye(n)
    Ah = np.exp(rng.uniform(np.log(0.05), np.log(3.0), (count, 1, 1))) * rng.normal(size=(count, n, n)) / np.sqrt(n)
    h = np.exp(rng.uniform(np.log(0.05), np.log(3.0), count))
    return A, Ah, h


def full_path(A, Ah, h, monkeypatch):
    """The abscissa by the collocation path alone (the certified path switched off)."""
    with monkeypatch.context() as m:
        m.setattr(_roots, "CERT_MIN_N", 10 ** 9)
        return np.asarray(spectral_abscissa(A, Ah, h))


def certified(A, Ah, h):
    """(abscissa, certified flags) of the certified pass alone (no fallback)."""
    n = A.shape[-1]
    s, ok, cert = _roots._certified_batched(jnp.asarray(A), jnp.asarray(Ah), jnp.asarray(h), _roots.CERT_ROOTS,
                                            _roots.CERT_NODES, _roots.DEFAULT_NEWTON,
                                            max(32, _roots.CERT_SAMPLES * n))
    return np.asarray(s)[:, 0].real, np.asarray(cert)


def test_count_matches_an_independent_count():
    """_count_right with nothing divided out against the refined NumPy count of test_batched_roots, on
    lines through the middle of the spectrum (several roots right of them) where it is conclusive."""
    A, Ah, h = random_family(3, 6, 3)
    alpha = np.asarray(spectral_abscissa(A, Ah, h))
    count = jax.jit(jax.vmap(lambda a, b, c, beta: _roots._count_right(a, b, c, beta, jnp.zeros(1, complex),
                                                                       jnp.zeros(1, bool), 400)))
    betas = np.concatenate([alpha - 0.3, alpha - 1.0])
    z, ok = (np.asarray(x) for x in count(*(np.concatenate([x, x]) for x in (A, Ah, h)), betas))
    assert ok.sum() >= 8
    for i in np.flatnonzero(ok):
        j = i % len(h)
        assert z[i] == round(roots_right_of(A[j], Ah[j], h[j], betas[i])), (i, z[i])


def test_scalar_equations_match_lambert_w():
    """ẋ = a x + b x(t − h): a certified first root is the principal Lambert W root; the long chain
    (−4.12, 0.0103, 3.45), whose rightmost root a 3-interval collocation misses, is not certified."""
    cases = [(-1.0, -2.0, 1.0), (0.5, -1.0, 1.0), (-1.0, 0.5, 2.0), (1.0, -3.0, 0.3), (-2.0, 1.5, 0.7),
             (0.2, -0.1, 5.0), (-4.12, 0.0103, 3.45)]
    a, b, h = (np.array(c) for c in zip(*cases))
    got, cert = certified(a[:, None, None], b[:, None, None], h)
    want = np.array([max(lambert_roots(*c, range(-60, 61)), key=lambda z: z.real).real for c in cases])
    assert cert[:6].sum() >= 5 and not cert[6]
    np.testing.assert_allclose(got[cert], want[cert], rtol=0, atol=1e-12)


def test_certified_abscissa_matches_a_fine_collocation():
    """14 random 6-state systems, one with a NaN and one at h = 0: wherever the count certifies, the
    abscissa is a 32-interval NumPy collocation's (test_batched_scale) to 1e-10, and most are
    certified; the public function (fallbacks included) agrees too, returns NaN for NaN input and
    the eigenvalues of A + A_h at h = 0."""
    A, Ah, h = random_family(16, 16, 6)
    A[14, 0, 0] = np.nan
    h[15] = 0.0
    got, cert = certified(A, Ah, h)
    want = np.array([reference_abscissa(A[i], Ah[i], h[i]) for i in range(14)])
    assert cert[:14].sum() >= 10 and cert[15] and not cert[14], cert
    ok = cert[:14]
    np.testing.assert_allclose(got[:14][ok], want[ok], rtol=1e-10, atol=1e-12)
    public = np.asarray(spectral_abscissa(A, Ah, h))
    np.testing.assert_allclose(public[:14], want, rtol=1e-10, atol=1e-12)
    assert np.isnan(public[14])
    assert abs(public[15] - np.linalg.eigvals(A[15] + Ah[15]).real.max()) <= 1e-12


@pytest.mark.slow
def test_few_hundred_systems_n_2_to_16(monkeypatch):
    """80 systems each at n = 2, 4, 8, 12, 16 (two families: the bench's and random_family): the
    public abscissa (certified, or fallen back) equals the full path's to 1e-10 relative."""
    from benchmarks.sections.batched_scale import systems

    report = []
    for n in (2, 4, 8, 12, 16):
        A1, Ah1, _, _, _, h1 = systems(n, 40, seed=7)
        A2, Ah2, h2 = random_family(100 + n, 40, n)
        A, Ah, h = np.concatenate([A1, A2]), np.concatenate([Ah1, Ah2]), np.concatenate([h1, h2])
        _, cert = certified(A, Ah, h)
        want = full_path(A, Ah, h, monkeypatch)
        got = np.asarray(spectral_abscissa(A, Ah, h)) if n >= _roots.CERT_MIN_N else \
            np.where(cert, certified(A, Ah, h)[0], want)
        np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-12)
        report.append(f"n={n}: {int((~cert).sum())} of {len(h)} fell back")
    print("; ".join(report))
