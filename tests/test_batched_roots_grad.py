"""Derivatives of spectral_abscissa / rightmost_roots against central finite differences (issue 13).

Property test: seeded random systems (n = 1–4, random delay) whose rightmost root is simple and
separated from the next root, reverse and forward mode, unbatched and batched, compared with
central differences of the reference root (NumPy collocation + Newton, continued from the
unperturbed root to each perturbed system, so the differences follow the same root).

``python tests/test_batched_roots_grad.py`` prints the share of systems that agree in each mode
(run it with ``PYTHONPATH`` pointing at another checkout to measure that code).
"""
import os
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

sys.path.insert(0, os.path.dirname(__file__))
from test_batched_roots import random_systems, ref_polish, ref_roots  # noqa: E402

from jaxdelay import _aot  # noqa: E402
from jaxdelay.batched import rightmost_roots, spectral_abscissa  # noqa: E402

SEED, COUNT = 13, 200
EPS = 1e-6          # central-difference step in every parameter
RTOL = 1e-5         # agreement: max |g − fd| ≤ RTOL · max |fd|
SEP = 1e-2          # separation of the rightmost root, relative to 1 + |s|


def simple_rightmost(A, Ah, h):
    """The reference rightmost root where it is simple and separated by SEP; else None."""
    r = ref_roots(A, Ah, h, k=8)
    s0 = r[0]
    scale = 1.0 + abs(s0)
    if abs(s0.imag) > 1e-10 * scale and abs(s0.imag) < SEP * scale:
        return None                                   # a conjugate pair about to meet
    others = [x for x in r[1:] if min(abs(x - s0), abs(x - np.conj(s0))) > 1e-8 * scale]
    if not others or s0.real - max(x.real for x in others) < SEP * scale:
        return None
    n = A.shape[-1]
    if n > 1:
        sv = np.linalg.svd(s0 * np.eye(n) - A - Ah * np.exp(-s0 * h), compute_uv=False)
        if sv[-2] < SEP * sv[0]:
            return None                               # two null vectors: a semisimple multiple root
    return s0


def pack(A, Ah, h):
    return np.concatenate([A.ravel(), Ah.ravel(), [h]])


def unpack(P, n):
    """(..., 2n²+1) → A (..., n, n), A_h (..., n, n), h (...)."""
    k = n * n
    lead = P.shape[:-1]
    return P[..., :k].reshape(lead + (n, n)), P[..., k:2 * k].reshape(lead + (n, n)), P[..., 2 * k]


def finite_differences(p, n, s0):
    """Central differences of (Re s, |Im s|) of the reference root: two arrays (2n²+1,)."""
    m = p.size
    Pp = p + EPS * np.eye(m)
    Pm = p - EPS * np.eye(m)
    roots = [ref_polish(*unpack(P, n), np.full(m, s0, complex)) for P in (Pp, Pm)]
    dre = (roots[0].real - roots[1].real) / (2 * EPS)
    dim = (np.abs(roots[0].imag) - np.abs(roots[1].imag)) / (2 * EPS)
    return dre, dim


def property_set(seed=SEED, count=COUNT):
    """Random systems with a simple rightmost root, grouped by n: {n: (P (B, m), s0 (B,))}."""
    groups = {}
    for A, Ah, h in random_systems(seed, 4 * count):
        s0 = simple_rightmost(A, Ah, h)
        if s0 is not None:
            groups.setdefault(A.shape[-1], []).append((pack(A, Ah, h), s0))
            if sum(len(g) for g in groups.values()) == count:
                break
    return {n: (np.array([p for p, _ in g]), np.array([s for _, s in g])) for n, g in sorted(groups.items())}


def gradients(P, n):
    """The abscissa and its derivative in (A, A_h, h) for each row of P (B, m), in five modes:
    (abscissa (B,), {mode: (B, m)})."""
    f1 = lambda p: spectral_abscissa(*unpack(p, n))
    fb = lambda P: spectral_abscissa(*unpack(P, n))
    Pj = jnp.asarray(P)
    B, m = P.shape
    basis = jnp.broadcast_to(jnp.eye(m)[:, None, :], (m, B, m))      # e_k in every system at once
    a, jvps = jax.vmap(lambda t: jax.jvp(fb, (Pj,), (t,)), out_axes=(None, 1))(basis)
    g1, j1 = jax.jit(jax.grad(f1)), jax.jit(jax.jacfwd(f1))
    return np.asarray(a), {
        "grad": np.array([g1(p) for p in Pj]),
        "jacfwd": np.array([j1(p) for p in Pj]),
        "grad batched": np.asarray(jax.grad(lambda P: fb(P).sum())(Pj)),
        "jvp batched": np.asarray(jvps),
        "vmap(grad)": np.asarray(jax.vmap(jax.grad(f1))(Pj)),
    }


def imag_gradients(P, n):
    """d|Im s₀|/d(A, A_h, h) of the rightmost root, batched reverse mode: (B, m)."""
    f = lambda P: jnp.abs(rightmost_roots(*unpack(P, n))[..., 0].imag).sum()
    return np.asarray(jax.grad(f)(jnp.asarray(P)))


def agrees(g, fd):
    """Per row: max |g − fd| ≤ RTOL·max |fd| (NaN never agrees)."""
    err = np.max(np.abs(g - fd), axis=-1)
    return np.isfinite(err) & (err <= RTOL * np.max(np.abs(fd), axis=-1) + 1e-12)


def evaluate(seed=SEED, count=COUNT, imag=True):
    """{mode: bool (count,)}, plus 'root' (the library's abscissa is the reference's to 1e-9),
    'complex' (the rightmost root is a complex pair) and, with ``imag``, 'imag' (d|Im s₀|
    agrees; True for real roots)."""
    out = {}
    for n, (P, s0) in property_set(seed, count).items():
        fd = [finite_differences(p, n, s) for p, s in zip(P, s0)]
        a, grads = gradients(P, n)
        res = {"root": np.abs(a - s0.real) <= 1e-9 * (1 + np.abs(s0))}
        res.update({k: agrees(g, np.array([f[0] for f in fd])) for k, g in grads.items()})
        res["complex"] = np.abs(s0.imag) > 1e-10 * (1 + np.abs(s0))
        if imag:
            res["imag"] = agrees(imag_gradients(P, n), np.array([f[1] for f in fd])) | ~res["complex"]
        for k, v in res.items():
            out.setdefault(k, []).append(v)
        _aot.trim_staging()   # each n compiles its own shapes: keep the worker's memory to one group's (~0.3 GB)
    return {k: np.concatenate(v) for k, v in out.items()}


@pytest.fixture(scope="module")
def results():
    return evaluate()


def test_property_set_covers_real_and_complex_roots_and_all_sizes(results):
    c = results["complex"]
    assert c.size == COUNT and 0.2 < c.mean() < 0.8


@pytest.mark.parametrize("mode", ["root", "grad", "jacfwd", "grad batched", "jvp batched", "vmap(grad)", "imag"])
def test_derivatives_match_central_differences(results, mode):
    ok = results[mode]
    assert ok.all(), f"{mode}: {np.count_nonzero(~ok)} of {ok.size} systems disagree"



# --- the conventions where the implicit-function derivative does not apply ---

def test_issue_example_gradient():
    """Issue 13's system: grad and jacfwd equal the central differences (∂/∂A₀₀ = 0.865)."""
    A, Ah, h = np.array([[-1.0, 0.3], [0.2, -2.0]]), np.diag([0.1, 0.2]), 0.5
    f = lambda A: spectral_abscissa(A, Ah, h)
    fd = np.zeros((2, 2))
    for i in range(2):
        for j in range(2):
            E = np.zeros((2, 2))
            E[i, j] = EPS
            fd[i, j] = (float(f(A + E)) - float(f(A - E))) / (2 * EPS)
    np.testing.assert_allclose(np.asarray(jax.grad(f)(A)), fd, rtol=1e-6)
    np.testing.assert_allclose(np.asarray(jax.jacfwd(f)(A)), fd, rtol=1e-6)
    assert abs(fd[0, 0] - 0.8650752) < 1e-6


def test_zero_delay_derivative_is_the_eigenvalue_derivative():
    """h = 0: d/dA is that of the eigenvalue of A + A_h (left/right eigenvectors), d/dh the
    one-sided derivative at 0⁺ (forward differences)."""
    rng = np.random.default_rng(4)
    A, Ah = rng.normal(size=(3, 3)) - np.eye(3), 0.3 * rng.normal(size=(3, 3))
    lam, V = np.linalg.eig(A + Ah)
    k = np.argmax(lam.real)
    U = np.linalg.inv(V).conj().T                      # columns: left eigenvectors, U^H V = I
    want = np.real(np.conj(U[:, k])[:, None] * V[:, k][None, :])
    f = lambda A, h: spectral_abscissa(A, Ah, h)
    gA, gh = jax.grad(f, argnums=(0, 1))(A, 0.0)
    np.testing.assert_allclose(np.asarray(gA), want, rtol=1e-8, atol=1e-12)
    fwd = (float(f(A, 1e-7)) - float(f(A, 0.0))) / 1e-7
    assert abs(float(gh) - fwd) < 1e-5 * (1 + abs(fwd))


def test_padding_and_multiple_roots_have_zero_not_nan_derivatives():
    # h = 0 with num > n: −inf padding
    A, Ah = np.array([[-1.0, 0.3], [0.2, -2.0]]), np.diag([0.1, 0.2])
    J = np.asarray(jax.jacfwd(lambda A: rightmost_roots(A, Ah, 0.0, num=4).real)(A))
    assert np.isfinite(J).all() and (J[2:] == 0).all() and (J[:2] != 0).any()
    # a semisimple double root (two null vectors): A = −I, A_h = 0.5 I
    g = jax.grad(lambda A: spectral_abscissa(A, 0.5 * np.eye(2), 1.0))(-np.eye(2))
    assert np.isfinite(np.asarray(g)).all() and (np.asarray(g) == 0).all()
    # near a defective (double real) root: b h e^{−ah} = −1/e; finite in both modes
    b = -np.exp(-1.0)
    for d in (jax.grad, jax.jacfwd):
        g = d(lambda b: spectral_abscissa(jnp.array([[0.0]]), b[None, None], 1.0))(jnp.asarray(b))
        assert np.isfinite(float(g))


def test_a_nan_system_does_not_spoil_the_others_in_a_batch():
    A = np.array([[[np.nan, 0.0], [0.0, -1.0]], [[-1.0, 0.3], [0.2, -2.0]]])
    Ah = np.broadcast_to(np.diag([0.1, 0.2]), (2, 2, 2))
    g = np.asarray(jax.grad(lambda A: jnp.nansum(spectral_abscissa(A, Ah, 0.5)))(A))
    alone = np.asarray(jax.grad(lambda A: spectral_abscissa(A, Ah[1], 0.5))(A[1]))
    np.testing.assert_allclose(g[1], alone, rtol=1e-12)


def test_gradient_of_a_system_that_needs_the_second_pass():
    """ẋ = −4.12 x + 0.0103 x(t − 3.45) batched with an easy system: d s/d b of the principal
    root in closed form, W′(x) = W / (x (1 + W)), x = b h e^{−ah}."""
    import scipy.special as sp
    a, b, h = -4.12, 0.0103, 3.45
    x = b * h * np.exp(-a * h)
    W = sp.lambertw(x).real
    want = W / (x * (1 + W)) * np.exp(-a * h)
    Ah = jnp.array([[[b]], [[-2.0]]])
    f = lambda Ah: spectral_abscissa(jnp.array([[[a]], [[-1.0]]]), Ah, jnp.array([h, 1.0])).sum()
    g = np.asarray(jax.grad(f)(Ah))
    assert abs(g[0, 0, 0] - want) < 1e-8 * abs(want)



def float32_errors(seed=SEED, count=COUNT):
    """Float32 abscissa (relative to 1 + |s|) and batched-gradient relative errors on the property
    set, against the float64 reference and its central differences; and the status share."""
    err, grad, ok = [], [], []
    for n, (P, s0) in property_set(seed, count).items():
        A, Ah, h = (x.astype(np.float32) for x in unpack(P, n))
        s, st = (np.asarray(x) for x in rightmost_roots(A, Ah, h, return_status=True))
        err.append(np.abs(s[:, 0].real - s0.real) / (1 + np.abs(s0)))
        ok.append(st[:, 0])
        g = np.asarray(jax.grad(lambda P: spectral_abscissa(*unpack(P, n)).sum())(jnp.asarray(P, jnp.float32)))
        fd = np.array([finite_differences(p, n, s)[0] for p, s in zip(P, s0)])
        grad.append(np.max(np.abs(g - fd), axis=1) / np.max(np.abs(fd), axis=1))
    return np.concatenate(err), np.concatenate(grad), np.concatenate(ok)

if __name__ == "__main__":
    jax.config.update("jax_enable_x64", True)
    r = evaluate(imag="--no-imag" not in sys.argv)
    c = r.pop("complex")
    print(f"{c.size} systems ({np.count_nonzero(c)} with a complex rightmost pair), seed {SEED}")
    for k, v in r.items():
        print(f"{k:14s} {v.mean():7.1%}   real {v[~c].mean():7.1%}   complex {v[c].mean():7.1%}")
    if "--float32" in sys.argv:
        e, g, ok = float32_errors()
        print(f"float32: abscissa error max {e.max():.1e} (median {np.median(e):.1e}), gradient relative "
              f"error max {g.max():.1e} (median {np.median(g):.1e}), status True {ok.mean():.1%}")
