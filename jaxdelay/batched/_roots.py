"""Rightmost characteristic roots of ẋ = A x + A_h x(t − h): spectral collocation, then Newton.

The infinitesimal generator of the delay equation acts on the history segment on [−h, 0]. Its
Chebyshev collocation on N + 1 nodes (Breda, Maset and Vermiglio) is an n(N+1) matrix whose
rightmost eigenvalues converge spectrally fast to the rightmost roots of
det(sI − A − A_h e^{−sh}) = 0. A few Newton steps on that determinant then polish each one to
machine precision; the polish is also what carries the derivative (implicit function theorem).
"""
from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

from ._common import batch_shape, broadcast_batch, complex_dtype, float_dtype
from ._linalg import solve as small_solve

DEFAULT_NODES = 10
DEFAULT_NEWTON = 6


def _cheb(N: int) -> np.ndarray:
    """Chebyshev differentiation matrix on x_j = cos(jπ/N), j = 0..N (Trefethen, Spectral Methods in MATLAB)."""
    x = np.cos(np.pi * np.arange(N + 1) / N)
    c = np.hstack([2.0, np.ones(N - 1), 2.0]) * (-1.0) ** np.arange(N + 1)
    X = np.tile(x, (N + 1, 1)).T
    dX = X - X.T
    D = np.outer(c, 1.0 / c) / (dX + np.eye(N + 1))
    return D - np.diag(D.sum(axis=1))


def generator_matrix(A, Ah, h, N: int = DEFAULT_NODES):
    """Collocation of the infinitesimal generator: shape (..., n(N+1), n(N+1)).

    Block row 0 is the boundary condition u'(0) = A u(0) + A_h u(−h); block rows 1..N are the
    derivative (2/h) D ⊗ I at the nodes θ_j = (h/2)(cos(jπ/N) − 1). ``h`` must be > 0 here.
    """
    n = A.shape[-1]
    D = jnp.asarray(_cheb(N)[1:], dtype=A.dtype)                     # (N, N+1)
    I = jnp.eye(n, dtype=A.dtype)
    lower = jnp.kron(D, I)                                           # (nN, n(N+1))
    lower = (2.0 / h)[..., None, None] * lower
    zeros = jnp.zeros(A.shape[:-1] + (n * (N - 1),), A.dtype)
    top = jnp.concatenate([A, zeros, Ah], axis=-1)                   # (..., n, n(N+1))
    return jnp.concatenate([top, jnp.broadcast_to(lower, A.shape[:-2] + lower.shape[-2:])], axis=-2)


def _newton_step(A, Ah, h, s):
    """One Newton step on det M(s), M(s) = sI − A − A_h e^{−sh}: Δ = 1 / tr(M⁻¹ M′), M′ = I + h A_h e^{−sh}."""
    cdt = s.dtype
    n = A.shape[-1]
    I = jnp.eye(n, dtype=cdt)
    Ac, Ahc = A.astype(cdt), Ah.astype(cdt)
    e = jnp.exp(-s * h)[:, None, None]
    M = s[:, None, None] * I - Ac - Ahc * e
    Mp = I + h * Ahc * e
    return 1.0 / jnp.trace(small_solve(M, Mp), axis1=-2, axis2=-1)


def _newton(A, Ah, h, s, iters: int):
    """``iters`` Newton steps (no derivative); returns the refined s and |Δs| of the last step."""
    A, Ah, h = (jax.lax.stop_gradient(x) for x in (A, Ah, h))

    def step(s, _):
        ds = _newton_step(A, Ah, h, s)
        ds = jnp.where(jnp.isfinite(ds), ds, 0.0)
        return s - ds, jnp.abs(ds)

    s, dss = jax.lax.scan(step, s, None, length=iters)
    return s, dss[-1]


def _roots_one(A, Ah, h, num: int, N: int, newton: int):
    """The ``num`` rightmost roots of one system, sorted by decreasing real part (unbatched)."""
    fdt = A.dtype
    cdt = complex_dtype(fdt)
    n = A.shape[-1]
    positive = h > 0
    h_safe = jnp.where(positive, h, 1.0)
    # Starting points carry no derivative: the Newton polish carries it (implicit function).
    G = jax.lax.stop_gradient(generator_matrix(A, Ah, h_safe, N))
    ev_delay = jnp.linalg.eigvals(G).astype(cdt)
    ev0 = jnp.linalg.eigvals(jax.lax.stop_gradient(A + Ah)).astype(cdt)
    k_delay = min(num, ev_delay.shape[-1])
    _, idx = jax.lax.top_k(ev_delay.real, k_delay)
    start = ev_delay[idx]
    # h = 0: the roots are the eigenvalues of A + A_h (padded with −inf beyond n).
    k0 = min(num, n)
    _, idx0 = jax.lax.top_k(ev0.real, k0)
    start0 = ev0[idx0]
    pad = jnp.full((k_delay - k0,), -jnp.inf + 0j, dtype=cdt) if k_delay > k0 else jnp.zeros((0,), cdt)
    start0 = jnp.concatenate([start0, pad])[:k_delay]
    start = jnp.where(positive, start, start0)
    finite = jnp.isfinite(start)
    s_in = jnp.where(finite, start, 0.0)
    s_ref, last = _newton(A, Ah, h, s_in, newton)
    # Keep the polished root only where Newton settled near its start (it did not jump to another root).
    ok = jnp.isfinite(s_ref) & (jnp.abs(s_ref - s_in) <= 1e-2 * (1.0 + jnp.abs(s_in))) & (last <= 1e-6 * (1.0 + jnp.abs(s_ref)))
    s = jnp.where(ok, s_ref, s_in)
    # One more Newton step, differentiable: at a converged root its derivative is the implicit
    # function theorem's ds/dp = −(∂det/∂p)/(∂det/∂s). Unconverged starts get no derivative.
    ds = _newton_step(A, Ah, h, s)
    s = jnp.where(ok & jnp.isfinite(ds), s - jnp.where(ok & jnp.isfinite(ds), ds, 0.0), s)
    s = jnp.where(finite, s, start)
    order = jnp.argsort(-s.real)
    return s[order], ok[order] | ~finite[order]


@partial(jax.jit, static_argnames=("num", "N", "newton"))
def _roots_batched(A, Ah, h, num, N, newton):
    batch = A.shape[:-2]
    n = A.shape[-1]
    Af = A.reshape((-1, n, n))
    Ahf = Ah.reshape((-1, n, n))
    hf = h.reshape((-1,))
    s, ok = jax.vmap(lambda a, b, c: _roots_one(a, b, c, num, N, newton))(Af, Ahf, hf)
    return s.reshape(batch + s.shape[-1:]), ok.reshape(batch + ok.shape[-1:])


def _prepare(A, Ah, h):
    dt = float_dtype(A, Ah, h)
    batch = batch_shape((A, 2), (Ah, 2), (h, 0))
    A = broadcast_batch(A, batch, 2, dt)
    Ah = broadcast_batch(Ah, batch, 2, dt)
    h = broadcast_batch(h, batch, 0, dt)
    if A.shape[-1] != A.shape[-2] or Ah.shape[-2:] != A.shape[-2:]:
        raise ValueError(f"Incompatible dimensions: A is {A.shape[-2:]} and Ah is {Ah.shape[-2:]}; both must be n×n")
    return A, Ah, h


def rightmost_roots(A, Ah, h, num: int = 4, *, N: int = DEFAULT_NODES, newton: int = DEFAULT_NEWTON, return_status: bool = False):
    """The ``num`` rightmost roots of det(sI − A − A_h e^{−sh}) = 0, by decreasing real part.

    Parameters
    ----------
    A, Ah : array (..., n, n)
        System and delayed-state matrices (batch axes broadcast against ``h``).
    h : array (...)
        Constant delay, ≥ 0. ``h = 0`` gives the eigenvalues of A + A_h (then at most n roots;
        the rest are −inf).
    num : int
        How many roots to return (static).
    N : int
        Number of Chebyshev collocation intervals (static); the generator matrix is n(N+1) square.
        The collocation only supplies starting points; accuracy comes from the Newton polish. Raise
        N when ``h`` times the size of A, A_h is large (roots far from the origin).
    newton : int
        Newton steps on the characteristic determinant (static).
    return_status : bool
        Also return a boolean array (..., num): True where the Newton polish converged; where
        False the collocation eigenvalue is returned unpolished (accurate to its own error only).

    Returns
    -------
    roots : complex array (..., num)

    Notes
    -----
    Float64 is needed for the 1e-8 accuracy; float32 measured ~1e-7 absolute on the test systems
    (scalar and 3-state), and degrades near multiple roots (Newton converges linearly there).
    Non-symmetric ``eig`` (``jnp.linalg.eigvals`` of the collocation matrix) is the one step whose
    placement depends on the backend. On the CPU it is LAPACK ``geev`` (the path tested here). On a
    GPU, jax 0.10 lowers it to cuSOLVER ``Xgeev`` on the device when cuSOLVER ≥ 11.7.1 is present,
    and otherwise to a "hybrid" kernel that copies each matrix to the host and runs LAPACK (or
    MAGMA with ``jax_gpu_use_magma``) there: correct, but host-bound. Older jaxlib versions had no
    GPU ``eig`` and raised ``NotImplementedError``; there, put the inputs on the CPU
    (``jax.device_put(x, jax.devices("cpu")[0])``). The Newton polish and everything else run on
    any device. (The GPU paths were read from jax's source, not run: no GPU was available.)

    References
    ----------
    D. Breda, S. Maset, R. Vermiglio, "Pseudospectral differencing methods for characteristic roots
    of delay differential equations", SIAM J. Sci. Comput. 27 (2005) 482–495.

    Examples
    --------
    >>> import jax; jax.config.update("jax_enable_x64", True)
    >>> from jaxdelay import rightmost_roots
    >>> rightmost_roots([[[-1.0]]], [[[-2.0]]], 1.0, num=2).shape
    (1, 2)
    """
    A, Ah, h = _prepare(A, Ah, h)
    s, ok = _roots_batched(A, Ah, h, int(num), int(N), int(newton))
    return (s, ok) if return_status else s


def spectral_abscissa(A, Ah, h, *, N: int = DEFAULT_NODES, num: int = 4, newton: int = DEFAULT_NEWTON):
    """Largest real part of the roots of det(sI − A − A_h e^{−sh}) = 0 (contract).

    Parameters
    ----------
    A, Ah : array (..., n, n)
    h : array (...), constant delay ≥ 0 (``h = 0`` means the eigenvalues of A + A_h).
    N, num, newton : static accuracy knobs, see :func:`rightmost_roots`.

    Returns
    -------
    array (...): the spectral abscissa; < 0 means exponentially stable at that constant delay.
    Differentiable (``jax.grad``) where the rightmost root is simple and unique up to conjugation.

    Notes
    -----
    Accurate to about 1e-14 in float64 on simple roots (tests: Lambert W at 1e-8); float32 measured
    ~1e-7. Default N = 10 collocation intervals; roots with |s|·h large need a larger N. On GPUs see :func:`rightmost_roots` (non-symmetric ``eig``).

    Examples
    --------
    >>> import jax; jax.config.update("jax_enable_x64", True)
    >>> from jaxdelay import spectral_abscissa
    >>> float(spectral_abscissa([[-1.0]], [[0.5]], 0.0))
    -0.5
    """
    return rightmost_roots(A, Ah, h, num=num, N=N, newton=newton).real[..., 0]
