"""spectral_abscissa / rightmost_roots against Lambert W, eig(A + A_h), loops, finite differences,
a 40-interval NumPy reference and the argument principle (nothing right of the abscissa missed).

``python tests/test_batched_roots.py --before OTHER/jaxdelay/batched/_roots.py`` prints accuracy,
miss counts and speed of this checkout's root finder beside another's (one process)."""
import functools
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.special as sp

from jaxdelay.batched import generator_matrix, rightmost_roots, spectral_abscissa
from jaxdelay.batched import _roots  # internals by attribute: the module also imports with older checkouts

# ẋ = a x + b x(t − h): roots s = a + W_k(b h e^{−a h}) / h; the rightmost is the principal branch.
CASES = [(-1.0, -2.0, 1.0), (0.5, -1.0, 1.0), (-1.0, 0.5, 2.0), (0.0, -1.0, 1.5), (1.0, -3.0, 0.3),
         (-2.0, 1.5, 0.7), (0.2, -0.1, 5.0), (0.0, -0.2, 3.0)]


def lambert_roots(a, b, h, branches=range(-3, 4)):
    return np.array([a + sp.lambertw(b * h * np.exp(-a * h), k) / h for k in branches])


# --- NumPy references, independent of the library code (also used by test_batched_roots_grad) ---

@functools.lru_cache
def ref_cheb(N):
    """Chebyshev differentiation matrix on cos(jπ/N) by the explicit formulas (Trefethen, ch. 6)."""
    x = np.cos(np.pi * np.arange(N + 1) / N)
    c = np.where((np.arange(N + 1) == 0) | (np.arange(N + 1) == N), 2.0, 1.0)
    D = np.zeros((N + 1, N + 1))
    for i in range(N + 1):
        for j in range(N + 1):
            if i != j:
                D[i, j] = c[i] / c[j] * (-1.0) ** (i + j) / (x[i] - x[j])
    D[0, 0], D[N, N] = (2 * N**2 + 1) / 6, -(2 * N**2 + 1) / 6
    for i in range(1, N):
        D[i, i] = -x[i] / (2 * (1 - x[i] ** 2))
    return D


def ref_polish(A, Ah, h, s, iters=8):
    """Newton on det M(s), M = sI − A − A_h e^{−sh}, for stacks A, Ah (..., n, n), h (...), s (...)."""
    n = A.shape[-1]
    I = np.eye(n)
    for _ in range(iters):
        e = np.exp(-s * h)[..., None, None]
        M = s[..., None, None] * I - A - Ah * e
        Mp = I + h[..., None, None] * Ah * e if np.ndim(h) else I + h * Ah * e
        s = s - _newton_delta(M, np.broadcast_to(Mp, M.shape))
    return s


def _newton_delta(M, Mp):
    """1 / tr(M⁻¹ M′) on stacks; 0 where M is exactly singular (s is a root already)."""
    try:
        X = np.linalg.solve(M, Mp)
    except np.linalg.LinAlgError:
        X = np.full(M.shape, np.inf + 0j)
        for i in np.ndindex(M.shape[:-2]):
            try:
                X[i] = np.linalg.solve(M[i], Mp[i])
            except np.linalg.LinAlgError:
                pass
    with np.errstate(all="ignore"):
        ds = 1.0 / np.trace(X, axis1=-2, axis2=-1)
    return np.where(np.isfinite(ds), ds, 0.0)


def ref_roots(A, Ah, h, k=8, N=40):
    """The k rightmost roots of one system (h > 0): 40-interval collocation, then Newton; only
    those whose residual σ_min(M(s)) is at rounding level are kept."""
    n = A.shape[-1]
    G = np.zeros((n * (N + 1), n * (N + 1)))
    G[:n, :n], G[:n, -n:] = A, Ah
    G[n:] = np.kron(ref_cheb(N)[1:], np.eye(n)) * (2.0 / h)
    ev = np.linalg.eigvals(G)
    ev = ev[np.argsort(-ev.real)][: 2 * k]
    s = ref_polish(np.broadcast_to(A, ev.shape + A.shape), np.broadcast_to(Ah, ev.shape + A.shape), np.full(ev.shape, h), ev)
    # keep the true roots only: σ_min(M(s)) at rounding level (a spurious start polishes to junk)
    e = np.exp(-s * h)
    sv = np.linalg.svd(s[:, None, None] * np.eye(n) - A - Ah * e[:, None, None], compute_uv=False)
    size = np.abs(s) + np.linalg.norm(A, 2) + np.linalg.norm(Ah, 2) * np.abs(e)
    s = s[np.isfinite(s) & (sv[:, -1] <= 1e-12 * size)]
    return s[np.argsort(-s.real)][:k]


def roots_right_of(A, Ah, h, alpha, rounds=12):
    """Number of roots with Re s > alpha, by the argument principle on the line Re s = alpha
    (no collocation): Δ arg det M over the line is π(n − 2Z) for a retarded equation. The grid
    is refined where the phase moves by more than π/8 between points. Returns a float, close to
    an integer when the phase was resolved."""
    n = A.shape[-1]
    c = np.linalg.norm(A, 2) + np.linalg.norm(Ah, 2) * np.exp(-alpha * h)
    W = 40.0 * c + 1.0
    det = lambda w: np.linalg.det((alpha + 1j * w)[:, None, None] * np.eye(n) - A
                                  - Ah * np.exp(-(alpha + 1j * w) * h)[:, None, None])
    # fine enough that no interval holds two roots near the line (their π each would alias)
    w = np.linspace(0.0, W, int(min(200_000, 100 + W * max(200.0, 4 * h))))
    d = det(w)
    for _ in range(rounds):
        dphi = np.angle(d[1:] / d[:-1])
        bad = np.flatnonzero(np.abs(dphi) > np.pi / 8)
        if bad.size == 0:
            break
        new = (w[bad, None] + (w[bad + 1] - w[bad])[:, None] * np.arange(1, 8)[None] / 8).ravel()
        w = np.concatenate([w, new])
        order = np.argsort(w)
        w, d = w[order], np.concatenate([d, det(new)])[order]
    dphi = np.angle(d[1:] / d[:-1])
    # real data: the lower half-line mirrors the upper; beyond W, det M ≈ s^n
    total = 2 * (dphi.sum() + n * (np.pi / 2 - np.angle(alpha + 1j * w[-1])))
    return (n - total / np.pi) / 2


def random_systems(seed, count, n_values=(1, 2, 3, 4), rho_max=None):
    """Seeded random (A, A_h, h): stable and unstable, real and complex rightmost roots."""
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < count:
        n = int(rng.choice(n_values))
        A = np.exp(rng.uniform(np.log(0.3), np.log(3.0))) * rng.normal(size=(n, n)) / np.sqrt(n)
        A -= rng.uniform(-0.5, 2.5) * np.eye(n)
        Ah = np.exp(rng.uniform(np.log(0.05), np.log(3.0))) * rng.normal(size=(n, n)) / np.sqrt(n)
        h = float(np.exp(rng.uniform(np.log(0.02), np.log(4.0))))
        if rho_max is None or h * (np.linalg.norm(A) + np.linalg.norm(Ah)) <= rho_max:
            out.append((A, Ah, h))
    return out


def scalar_batch():
    a, b, h = (np.array(c) for c in zip(*CASES))
    return a[:, None, None], b[:, None, None], h


def test_abscissa_matches_lambert_w():
    A, Ah, h = scalar_batch()
    got = np.asarray(spectral_abscissa(A, Ah, h))
    want = np.array([lambert_roots(a, b, hh, [0])[0].real for a, b, hh in CASES])
    assert got.dtype == np.float64
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-8)


def test_rightmost_roots_match_lambert_branches():
    A, Ah, h = scalar_batch()
    got = np.asarray(rightmost_roots(A, Ah, h, num=3))
    for g, (a, b, hh) in zip(got, CASES):
        ref = lambert_roots(a, b, hh)
        # each computed root is one of the reference roots (conjugate pairs make order ambiguous)
        for s in g:
            assert np.min(np.abs(ref - s)) < 1e-8, (a, b, hh, g, ref)
        np.testing.assert_allclose(np.sort(g.real)[::-1], np.sort(ref.real)[::-1][:3], atol=1e-8)


def test_zero_delay_is_eig_of_sum():
    rng = np.random.default_rng(1)
    A = rng.normal(size=(5, 3, 3))
    Ah = rng.normal(size=(5, 3, 3))
    got = np.asarray(spectral_abscissa(A, Ah, np.zeros(5)))
    want = np.array([np.linalg.eigvals(a + b).real.max() for a, b in zip(A, Ah)])
    np.testing.assert_allclose(got, want, atol=1e-10)
    # continuity: a tiny delay is close to h = 0
    near = np.asarray(spectral_abscissa(A, Ah, np.full(5, 1e-6)))
    np.testing.assert_allclose(near, want, atol=1e-4)


def test_vmap_equals_loop_and_broadcasting():
    rng = np.random.default_rng(2)
    A = rng.normal(size=(5, 3, 3)) - 2 * np.eye(3)
    Ah = 0.5 * rng.normal(size=(5, 3, 3))
    h = rng.uniform(0.1, 1.5, size=5)
    batched = np.asarray(spectral_abscissa(A, Ah, h))
    loop = np.array([float(spectral_abscissa(A[i], Ah[i], h[i])) for i in range(5)])
    np.testing.assert_allclose(batched, loop, atol=1e-12)
    vm = np.asarray(jax.vmap(spectral_abscissa)(jnp.asarray(A), jnp.asarray(Ah), jnp.asarray(h)))
    np.testing.assert_allclose(vm, loop, atol=1e-12)
    # one system against a grid of delays: batch axes broadcast
    grid = np.asarray(spectral_abscissa(A[0], Ah[0], h))
    np.testing.assert_allclose(grid, [float(spectral_abscissa(A[0], Ah[0], x)) for x in h], atol=1e-12)


def test_jit_traces_once_per_shape():
    from jaxdelay import _aot

    with _aot.suspended():   # the jitted functions themselves (the program's export cache keeps its own calls)
        _traces_once_per_shape()


def _traces_once_per_shape():
    rng = np.random.default_rng(3)
    before = _roots._roots_batched._cache_size()
    traces = []

    @jax.jit
    def f(A, Ah, h):
        traces.append(1)
        return spectral_abscissa(A, Ah, h)

    for _ in range(3):
        f(rng.normal(size=(4, 2, 2)), rng.normal(size=(4, 2, 2)), rng.uniform(0, 1, 4))
    assert len(traces) == 1
    for _ in range(3):
        spectral_abscissa(rng.normal(size=(6, 2, 2)), rng.normal(size=(6, 2, 2)), rng.uniform(0, 1, 6), N=10)
    # the outer jit inlines; the direct calls with a fixed N add one entry for shape (6, 2, 2)
    assert _roots._roots_batched._cache_size() - before <= 2
    # the default N: a repeated call compiles nothing new (one variant per N and padded size)
    args = (rng.normal(size=(6, 2, 2)), rng.normal(size=(6, 2, 2)), rng.uniform(0, 1, 6))
    spectral_abscissa(*args)
    mid = _roots._roots_batched._cache_size()
    spectral_abscissa(*args)
    assert _roots._roots_batched._cache_size() == mid


def test_grad_matches_finite_differences():
    A = np.array([[0.0, 1.0], [-2.0, -0.5]])
    Ah = np.array([[0.0, 0.0], [-1.0, -0.2]])
    h = 0.7
    f = lambda A, Ah, h: spectral_abscissa(A, Ah, h)
    gA, gAh, gh = jax.grad(f, argnums=(0, 1, 2))(A, Ah, h)
    eps = 1e-6
    for M, g, which in ((A, gA, 0), (Ah, gAh, 1)):
        fd = np.zeros_like(M)
        for i in range(2):
            for j in range(2):
                E = np.zeros_like(M)
                E[i, j] = eps
                args_p = [A, Ah, h]
                args_m = [A, Ah, h]
                args_p[which] = M + E
                args_m[which] = M - E
                fd[i, j] = (float(f(*args_p)) - float(f(*args_m))) / (2 * eps)
        np.testing.assert_allclose(np.asarray(g), fd, rtol=1e-5, atol=1e-7)
    fdh = (float(f(A, Ah, h + eps)) - float(f(A, Ah, h - eps))) / (2 * eps)
    assert abs(float(gh) - fdh) < 1e-6
    # scalar: d/db of a + W(b h e^{−ah})/h in closed form, W' = W / (x (1 + W))
    a, b, hh = -1.0, -2.0, 1.0
    x = b * hh * np.exp(-a * hh)
    W = sp.lambertw(x)
    dref = (W / (x * (1 + W)) * np.exp(-a * hh)).real
    g = jax.grad(lambda b: spectral_abscissa(jnp.array([[a]]), b[None, None], hh))(jnp.asarray(b))
    assert abs(float(g) - dref) < 1e-8


def test_float32_inputs_stay_float32():
    A = np.array([[[-1.0]]], np.float32)
    Ah = np.array([[[-2.0]]], np.float32)
    out = spectral_abscissa(A, Ah, np.float32(1.0))
    assert out.dtype == jnp.float32
    assert abs(float(out[0]) - lambert_roots(-1.0, -2.0, 1.0, [0])[0].real) < 1e-4


def test_library_does_not_enable_x64():
    code = ("import jax, jaxdelay, jaxdelay.batched\n"
            "jaxdelay.spectral_abscissa([[-1.0]], [[-2.0]], 1.0)\n"
            "print(jax.config.jax_enable_x64, jaxdelay.spectral_abscissa([[-1.0]], [[-2.0]], 1.0).dtype)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["False", "float32"]


def test_nothing_raises_on_nan():
    out = np.asarray(spectral_abscissa(np.array([[[np.nan]], [[-1.0]]]), np.array([[[0.0]], [[0.5]]]), np.array([1.0, 0.0])))
    assert np.isnan(out[0]) and abs(out[1] + 0.5) < 1e-12


def test_newton_zero_returns_the_collocation_eigenvalues():
    A, Ah, h = np.array([[-1.0, 0.3], [0.2, -2.0]]), np.diag([0.1, 0.2]), 0.5
    s, ok = (np.asarray(x) for x in rightmost_roots(A, Ah, h, num=2, N=4, newton=0, return_status=True))
    ev = np.linalg.eigvals(np.asarray(generator_matrix(jnp.asarray(A), jnp.asarray(Ah), jnp.asarray(h), 4)))
    np.testing.assert_allclose(s, ev[np.argsort(-ev.real)][:2], atol=1e-12)
    # status: True where one Newton step would move the eigenvalue by less than 1e-6·(1 + |s|)
    err = np.abs(s - np.asarray(rightmost_roots(A, Ah, h, num=2, N=4)))
    np.testing.assert_array_equal(ok, err <= 1e-6 * (1 + np.abs(s)))
    assert ok[0] and not ok[1]


def test_rightmost_root_never_missed():
    """Moderate and wide random systems: the abscissa is a polished root, no root lies right of it
    (argument principle on Re s = α + 1e-6(1 + |s|), no collocation), and it is the 40-interval
    reference's where that reference resolves the system."""
    systems = random_systems(21, 40) + wide_systems(22, 40)
    for n in (1, 2, 3, 4):
        group = [x for x in systems if x[0].shape[-1] == n]
        A, Ah, h = (np.array([x[i] for x in group]) for i in range(3))
        s, ok = (np.asarray(x) for x in rightmost_roots(A, Ah, h, return_status=True))
        for i in range(len(group)):
            assert ok[i, 0], (n, i, s[i])
            a = s[i, 0].real
            z = roots_right_of(A[i], Ah[i], h[i], a + 1e-6 * (1 + abs(s[i, 0])))
            assert abs(z) < 0.3, (n, i, s[i], z)
            R = h[i] * (np.linalg.norm(A[i], 2) + np.linalg.norm(Ah[i], 2) * np.exp(-a * h[i]))
            if R < 25:
                ref = ref_roots(A[i], Ah[i], h[i], k=2)
                assert abs(a - ref[0].real) <= 1e-8 * (1 + abs(ref[0])), (n, i, s[i], ref)


def wide_systems(seed, count):
    """Random systems over a wide range of scales (R = h(‖A‖ + ‖A_h‖e^{−αh}) up to ~100)."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(count):
        n = int(rng.choice([1, 2, 3, 4]))
        A = np.exp(rng.uniform(np.log(0.1), np.log(10))) * rng.normal(size=(n, n)) / np.sqrt(n)
        A -= rng.uniform(-1, 5) * np.eye(n)
        Ah = np.exp(rng.uniform(np.log(0.02), np.log(10))) * rng.normal(size=(n, n)) / np.sqrt(n)
        out.append((A, Ah, float(np.exp(rng.uniform(np.log(0.01), np.log(5))))))
    return out


def test_second_pass_finds_the_root_a_small_collocation_misses():
    """ẋ = −4.12 x + 0.0103 x(t − 3.45): a long chain of roots with nearly equal real parts; the
    rightmost (Lambert W₀, real) needs |s|h up to R ≈ 23 resolved. N = 10 misses it, the default
    runs a second pass and finds it; a batch mixing it with an easy system gets both right."""
    a, b, hh = -4.12, 0.0103, 3.45
    want = max(lambert_roots(a, b, hh, range(-60, 61)), key=lambda z: z.real)
    s10, ok10 = rightmost_roots([[a]], [[b]], hh, N=10, return_status=True)
    assert not (np.asarray(ok10)[0] and abs(complex(s10[0]) - want) < 1e-8)
    A = np.array([[[a]], [[-1.0]]])
    Ah = np.array([[[b]], [[-2.0]]])
    h = np.array([hh, 1.0])
    N1 = _roots.nodes_for(A, Ah, h)
    _, _, resolved, _ = _roots._roots_batched(jnp.asarray(A), jnp.asarray(Ah), jnp.asarray(h), 2, N1, 3)
    assert list(np.asarray(resolved)) == [False, True]          # the first pass does not suffice
    s, ok = rightmost_roots(A, Ah, h, num=2, return_status=True)
    assert np.asarray(ok)[:, 0].all()
    assert abs(complex(s[0, 0]) - want) < 1e-10
    assert abs(complex(s[1, 0]) - lambert_roots(-1.0, -2.0, 1.0, [0])[0]) < 1e-10 or \
        abs(complex(s[1, 0]) - np.conj(lambert_roots(-1.0, -2.0, 1.0, [0])[0])) < 1e-10


@pytest.mark.parametrize("N,newton", [(6, 3), (10, 3), (16, 3), (10, 2)])
def test_resolved_scale_is_below_the_first_failure(N, newton):
    """Scalar equations, all Lambert W branches |k| ≤ 40: every root with |s|h ≤ resolved_scale
    is found by the collocation + Newton, and every collocation eigenvalue there polishes to a root."""
    rng = np.random.default_rng(N + 100 * newton)
    h = np.exp(rng.uniform(np.log(0.05), np.log(5), 300))
    a = rng.normal(size=300) * np.exp(rng.uniform(-2, 2.5, 300))
    b = rng.normal(size=300) * np.exp(rng.uniform(-3, 2.5, 300))
    roots = np.array([a + sp.lambertw(b * h * np.exp(-a * h), k) / h for k in range(-40, 41)]).T
    s, ok, _, _ = _roots._roots_batched(jnp.asarray(a[:, None, None]), jnp.asarray(b[:, None, None]), jnp.asarray(h), N + 1, N, newton)
    s, ok = np.asarray(s), np.asarray(ok)
    d = np.min(np.abs(s[:, :, None] - roots[:, None, :]), axis=2)
    good = ok & (d <= 1e-9 * (1 + np.abs(s)))
    limit = _roots.resolved_scale(N, newton)
    inside = np.isfinite(s) & (np.abs(s) * h[:, None] <= limit)
    assert good[inside].all()
    found = np.min(np.abs(roots[:, :, None] - np.where(good, s, np.inf)[:, None, :]), axis=2) <= 1e-9 * (1 + np.abs(roots))
    assert found[np.abs(roots) * h[:, None] <= limit].all()


def test_spurious_eigenvalues_are_not_returned():
    A, Ah, h = (np.array([x[i] for x in wide_systems(23, 40) if x[0].shape[-1] == 2]) for i in range(3))
    s, ok = (np.asarray(x) for x in rightmost_roots(A, Ah, h, num=6, return_status=True))
    bound = np.linalg.norm(A, 2, axis=(1, 2))[:, None] + np.linalg.norm(Ah, 2, axis=(1, 2))[:, None] * np.exp(-s.real * h[:, None])
    fin = np.isfinite(s)
    assert (np.abs(s[fin]) <= 1.02 * bound[fin] + 1e-8).all()
    # every returned finite root with status True is a root: σ_min(M(s)) at rounding level
    for i, j in zip(*np.nonzero(fin & ok)):
        M = s[i, j] * np.eye(2) - A[i] - Ah[i] * np.exp(-s[i, j] * h[i])
        sv = np.linalg.svd(M, compute_uv=False)
        assert sv[-1] <= 1e-10 * (1 + abs(s[i, j]) + bound[i, j])


def _study(before_path=None, size=2000, count=400):
    """Accuracy, misses and speed of the default root finder (and of another checkout's
    ``jaxdelay/batched/_roots.py`` loaded beside it, for a before/after in one process)."""
    import importlib.util

    versions = {"after": _roots}
    if before_path:
        spec = importlib.util.spec_from_file_location("jaxdelay.batched._roots_before", before_path)
        versions["before"] = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(versions["before"])
    rng = np.random.default_rng(0)
    a, b = rng.normal(size=count) * np.exp(rng.uniform(-2, 2, count)), rng.normal(size=count) * np.exp(rng.uniform(-2, 2, count))
    h = np.exp(rng.uniform(np.log(0.05), np.log(3), count))
    ref = np.array([lambert_roots(x, y, z, range(-40, 41)) for x, y, z in zip(a, b, h)])
    systems = random_systems(31, count) + wide_systems(32, count)
    for name, mod in versions.items():
        s = np.asarray(mod.rightmost_roots(a[:, None, None], b[:, None, None], h, num=3))
        err = np.max(np.min(np.abs(s[:, :, None] - ref[:, None, :]), axis=2))
        top = np.max(np.abs(s[:, 0].real - ref.real.max(axis=1)))
        miss = {"moderate": 0, "wide": 0}
        for n in (1, 2, 3, 4):
            idx = [k for k, x in enumerate(systems) if x[0].shape[-1] == n]
            A, Ah, hh = (np.array([systems[k][i] for k in idx]) for i in range(3))
            r, ok = (np.asarray(x) for x in mod.rightmost_roots(A, Ah, hh, return_status=True))
            for j, k in enumerate(idx):
                z = roots_right_of(A[j], Ah[j], hh[j], r[j, 0].real + 1e-6 * (1 + abs(r[j, 0])))
                miss["moderate" if k < count else "wide"] += int(not ok[j, 0] or abs(z) > 0.3)
        print(f"{name}: Lambert W ({count} scalar systems, 3 rightmost roots): max error {err:.1e}, "
              f"abscissa {top:.1e}; rightmost root missed or unconverged: {miss['moderate']} of {count} "
              f"moderate, {miss['wide']} of {count} wide systems (argument principle)", flush=True)
    _speed(versions, size)


def _speed(versions, size):
    import time

    def best(f, *args):
        jax.block_until_ready(f(*args))
        out = []
        for _ in range(3):
            t0 = time.perf_counter()
            jax.block_until_ready(f(*args))
            out.append(time.perf_counter() - t0)
        return min(out)

    rng = np.random.default_rng(1)
    for n in (2, 4, 6, 8):
        A = rng.normal(size=(size, n, n)) / np.sqrt(n) - 1.5 * np.eye(n)
        Ah = 0.5 * rng.normal(size=(size, n, n)) / np.sqrt(n)
        h = rng.uniform(0.1, 1.0, size)
        A, Ah, h = (jnp.asarray(x) for x in (A, Ah, h))
        t = {k: best(m.spectral_abscissa, A, Ah, h) for k, m in versions.items()}
        line = "  ".join(f"{k} {v:.3f} s" for k, v in t.items())
        if "before" in t:
            d = float(jnp.max(jnp.abs(versions["before"].spectral_abscissa(A, Ah, h) - versions["after"].spectral_abscissa(A, Ah, h))))
            line += f"  before/after {t['before'] / t['after']:.2f}x  max |Δ abscissa| {d:.1e}"
        print(f"spectral_abscissa n={n}, {size} systems (first-pass N = {_roots.nodes_for(A, Ah, h)}): {line}", flush=True)


if __name__ == "__main__":
    import argparse

    jax.config.update("jax_enable_x64", True)
    p = argparse.ArgumentParser(description="accuracy, misses and speed of rightmost_roots")
    p.add_argument("--before", help="path of another checkout's jaxdelay/batched/_roots.py to compare")
    p.add_argument("--size", type=int, default=2000)
    p.add_argument("--count", type=int, default=400)
    args = p.parse_args()
    _study(args.before, args.size, args.count)
