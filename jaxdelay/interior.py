"""Batched check of a certificate inside the polytope, where vertex LMIs are not a proof.

When both sides of a product B_u F C_y (or B_u F D_yw, D_u F C_y, D_u F D_yw) vary with the
parameter, the closed loop is quadratic in the convex weights α and Ω(α) < 0 at the vertices does
not imply Ω(α) < 0 inside (Parlakci 2023 assumes affine dependence; docs/limitations.md). This module
evaluates the same Ω̂ (:func:`jaxdelay.lmi.conditions.omega`, written once) at many convex weights
at once: the plant is combined at α first and then closed, Ω̂(α) is built with JAX under ``vmap``,
and its largest eigenvalue taken with ``jnp.linalg.eigvalsh``. A finite sample is evidence, never
a proof. Nothing here imports cvxpy.

The evaluation runs in float64 (a local ``jax.enable_x64`` scope) whatever the caller's setting:
in float32 relative margins below ~1e-6 would be rounding noise.
"""
from __future__ import annotations

from functools import partial
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ._system import make_vertex
from .lmi.conditions import jax_ops, NUMPY, omega
from .batched import polytope_points
from .batched import lapack


class InteriorResult(NamedTuple):
    """Outcome of :func:`interior_margins`.

    margins : (K,) relative margin −λ_max(Ω̃)/max|λ(Ω̃)| of Ω̃ = D^{-1/2} Ω̂(α) D^{-1/2}, D = |diag Ω̂(α)|,
        at each point, as the verifier's vertex margins (> 0: Ω̂ < 0 there, up to float64 rounding;
        NaN where Ω̂ is not finite).
    alpha : (K, N) the convex weights checked.
    kind : (K,) 0 vertex, 1 edge point, 2 Dirichlet sample.
    """

    margins: Any
    alpha: Any
    kind: Any


def sample_weights(n_vertices: int, samples: int, *, edge_points: int = 9, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Convex weights (K, N): the vertices, ``edge_points`` evenly spaced points on every edge,
    and ``samples`` Dirichlet(1, …, 1) draws (:func:`jaxdelay.batched.polytope_points`). Returns
    (alpha, kind) with kind as in :class:`InteriorResult`. Edges matter: a product of two varying
    sides is often worst near the middle of an edge, where uniform Dirichlet samples rarely land in
    high dimension."""

    N = int(n_vertices)
    alpha = polytope_points(N, int(samples), int(edge_points), seed)
    n_edge = N * (N - 1) // 2 * int(edge_points) if N > 1 else 0
    kind = np.concatenate([np.zeros(N, int), np.ones(n_edge, int), np.full(len(alpha) - N - n_edge, 2)])
    return alpha, kind


def _relative_margin(Om):
    """−λ_max/|λ|_max of the diagonally scaled symmetric part (as the verifier's vertex margins)."""
    Om = 0.5 * (Om + Om.T)
    dg = jnp.sqrt(jnp.abs(jnp.diag(Om)))
    dg = jnp.where(dg > 0, dg, 1.0)
    Om = Om / dg[:, None] / dg[None, :]
    ev = lapack.eigvalsh(Om)
    scale = jnp.maximum(jnp.abs(ev[0]), jnp.abs(ev[-1]))
    m = jnp.where(scale > 0, -ev[-1] / scale, 0.0)
    return jnp.where(jnp.all(jnp.isfinite(Om)), m, jnp.nan)


def _at(mats, a):
    return make_vertex(**{k: jnp.einsum("n,nij->ij", a, M) for k, M in mats.items()})


@partial(jax.jit, static_argnames=("has_q",))
def _margins(mats, F, P, Q, R, S, h_max, gamma2, d, alpha, has_q):
    ops = jax_ops()

    def one(a):
        Om = omega(_at(mats, a), F, P, Q if has_q else None, R, S, h_max, gamma2, d if has_q else None, ops=ops)
        return _relative_margin(Om)

    return jax.vmap(one)(alpha)


@partial(jax.jit, static_argnames=("condition",))
def _condition_margins(mats, F, lk, coef, gamma2, alpha, condition):
    """The smallest relative margin over the condition's negative blocks, at each weight."""
    ops = jax_ops()

    def one(a):
        blocks = condition.negative(_at(mats, a), F, lk, coef, gamma2, ops=ops)
        return jnp.min(jnp.stack([_relative_margin(M) for _, M in blocks]))

    return jax.vmap(one)(alpha)


def condition_interior_margins(plant, F, condition, lk: dict, h_max: float, gamma: float, d: float | None = None, *,
                               samples: int = 2000, edge_points: int = 9, seed: int = 0) -> InteriorResult:
    """:func:`interior_margins` for any registered condition (its negative-definite blocks at α).

    ``lk`` maps the condition's variable names to the certificate's matrices; the margin at α is
    the smallest over the condition's blocks. Evidence, not a proof (float64 eigenvalues).
    """
    alpha, kind = sample_weights(plant.n_vertices, samples, edge_points=edge_points, seed=seed)
    with jax.enable_x64(True):
        f64 = lambda x: jnp.asarray(x, jnp.float64)
        mats = {k: f64(getattr(plant, k)) for k in plant.names()}
        names = [v.name for v in condition.variables()]
        L = {k: f64(0.5 * (np.asarray(lk[k], float) + np.asarray(lk[k], float).T)) if v.symmetric else f64(lk[k])
             for k, v in zip(names, condition.variables())}
        coef = {k: f64(v) for k, v in condition.coefficients(float(h_max), d if condition.rate_bound else None,
                                                              _numpy_ops()).items()}
        m = np.asarray(_condition_margins(mats, f64(F), L, coef, f64(gamma) ** 2, f64(alpha), condition))
    return InteriorResult(m, alpha, kind)


def _numpy_ops():
    return NUMPY


def interior_margins(plant, F, P, Q, R, S, h_max: float, gamma: float, d: float | None = None, *,
                     samples: int = 2000, edge_points: int = 9, seed: int = 0, alpha=None) -> InteriorResult:
    """Relative margins of Ω̂(α) < 0 at many convex weights α (Parlakci 2023, eq. 8 / 19 at α).

    Parameters
    ----------
    plant : :class:`jaxdelay.System` the LMI is written for (the augmented plant for DOF).
    F : static gain (F̄ for DOF).
    P, Q, R, S : certificate matrices (Q None for Corollary 1/2); their symmetric parts are used.
    h_max, gamma, d : as in the certificate.
    samples, edge_points, seed : see :func:`sample_weights`; ignored when ``alpha`` is given.
    alpha : optional (K, N) weights to check instead.

    Returns
    -------
    :class:`InteriorResult`. A sampled check: evidence about the interior, not a proof.

    Examples
    --------
    >>> res = interior_margins(plant, F, P, None, R, S, 0.5, 2.0, samples=500)  # doctest: +SKIP
    >>> bool((res.margins > 0).all())                                           # doctest: +SKIP
    """
    if alpha is None:
        alpha, kind = sample_weights(plant.n_vertices, samples, edge_points=edge_points, seed=seed)
    else:
        alpha = np.atleast_2d(np.asarray(alpha, float))
        kind = np.full(alpha.shape[0], 2)
    sym = lambda M: None if M is None else 0.5 * (np.asarray(M, float) + np.asarray(M, float).T)
    has_q = Q is not None
    with jax.enable_x64(True):
        f64 = lambda x: jnp.asarray(x, jnp.float64)
        mats = {k: f64(getattr(plant, k)) for k in plant.names()}
        n = plant.n
        Qm = f64(sym(Q)) if has_q else jnp.zeros((n, n), jnp.float64)
        m = _margins(mats, f64(F), f64(sym(P)), Qm, f64(sym(R)), f64(sym(S)), f64(h_max), f64(gamma) ** 2,
                     f64(0.0 if d is None else d), f64(alpha), has_q)
        m = np.asarray(m)
    return InteriorResult(m, alpha, kind)
