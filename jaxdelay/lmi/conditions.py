"""The LMI of Parlakci (2023) Theorem 1, written once for every backend.

:func:`omega` builds the matrix of eq. (8) (Theorem 1), with Q = None giving eq. (19)
(Corollary 1); Theorem 2 / Corollary 2 (eqs. 25, 27) are the same function on the augmented plant
(:func:`jaxdelay.augment`), and Algorithm 1's Σ and Ψ (Steps 2 and 3) add the decay-rate shift
−λP of eq. (29) to the (1,1) block. The arithmetic is only ``@``, ``+``, ``*`` and transposes, so one
code path serves NumPy floats (screening), exact ``Fraction`` object arrays (the verifier), JAX
arrays (batched interior checks) and cvxpy expressions (every SDP). Nothing here imports cvxpy.

Form used. Reading notes correct the printed (4,4) block to −γ²I. We evaluate Ω̂ = T Ω T with the
congruence T = diag(I, I, I, I, h_max⁻¹ I, I), which moves h_max out of the products:

    [ A_c'P + P A_c + Q + R − S − λP   P A_h + S      0        P B_c     A_c' S     C_c' ]
    [ *                              −(1−d)Q − 2S     S        0         A_h' S     0    ]
    [ *                               *              −R − S    0         0          0    ]
    [ *                               *               *       −γ² I      B_c' S     D_c' ]
    [ *                               *               *        *        −S/h_max²   0    ]
    [ *                               *               *        *         *         −I    ]

T is invertible, so Ω̂ < 0 exactly when the paper's Ω < 0 (Sylvester's law of inertia); the
parameters then enter only as coefficients (h_max⁻², 1 − d), which keeps cvxpy problems DPP.
"""
from __future__ import annotations

from fractions import Fraction
from typing import Any

import numpy as np

from .._system import closed_loop


class Ops:
    """How to assemble blocks for one backend."""

    def __init__(self, bmat, zeros, eye, inv_sq):
        self.bmat, self.zeros, self.eye, self.inv_sq = bmat, zeros, eye, inv_sq


NUMPY = Ops(np.block, lambda r, c: np.zeros((r, c)), lambda k: np.eye(k), lambda h: 1.0 / (h * h))


def _obj_eye(k):
    E = np.zeros((k, k), dtype=object)
    for i in range(k):
        E[i, i] = Fraction(1)
    return E


EXACT = Ops(np.block, lambda r, c: np.zeros((r, c), dtype=object), _obj_eye, lambda h: Fraction(1) / (Fraction(h) ** 2))


def jax_ops():
    import jax.numpy as jnp

    return Ops(jnp.block, lambda r, c: jnp.zeros((r, c)), lambda k: jnp.eye(k), lambda h: 1.0 / (h * h))


def block_sizes(n: int, q: int, r: int) -> tuple[int, ...]:
    """Sizes of the six block rows of Ω: x(t), x(t−h), x(t−h_max), w, the S row, z."""
    return (n, n, n, q, n, r)


def omega(v, F, P, Q, R, S, h_max, gamma2, d=None, *, shift=None, ops: Ops = NUMPY):
    """The Theorem 1 matrix at one vertex (Parlakci 2023, eq. 8; Corollary 1 eq. 19 with Q=None).

    Parameters
    ----------
    v : a :class:`jaxdelay.Vertex` (or any object with A, Ah, Bw, Bu, Cz, Du, Dzw, Cy, Dyw).
        For Theorem 2 / Corollary 2 pass a vertex of the augmented plant and F = F̄.
    F : gain (m × p), array or cvxpy expression.
    P, Q, R, S : the Lyapunov–Krasovskii matrices of functional (9); Q=None drops the Q term
        (Corollary 1, any delay rate).
    h_max : delay bound; enters as ``ops.inv_sq(h_max)`` = h_max⁻² (see the module docstring).
    gamma2 : γ².
    d : bound on ḣ (only with Q).
    shift : λ of the decay-rate shift (eq. 29, Algorithm 1's Σ/Ψ): adds −λP to block (1,1).
    ops : backend (NUMPY, EXACT, jax_ops(), or the cvxpy ops of :mod:`.analysis`).

    Returns
    -------
    The symmetric matrix Ω̂ (congruent to Ω) of order 4n + q + r; the condition is Ω̂ < 0.
    """
    cl = closed_loop(v, F)
    n = cl.A.shape[-1]
    q = cl.B.shape[-1]
    r = cl.C.shape[-2]
    Z = ops.zeros
    PA = P @ cl.A
    b11 = PA + PA.T + R - S
    if Q is not None:
        b11 = b11 + Q
    if shift is not None:
        b11 = b11 - shift * P
    b22 = -2 * S if Q is None else -(1 - d) * Q - 2 * S
    upper = {
        (0, 0): b11, (0, 1): P @ cl.Ah + S, (0, 2): Z(n, n), (0, 3): P @ cl.B, (0, 4): cl.A.T @ S, (0, 5): cl.C.T,
        (1, 1): b22, (1, 2): S, (1, 3): Z(n, q), (1, 4): cl.Ah.T @ S, (1, 5): Z(n, r),
        (2, 2): -R - S, (2, 3): Z(n, q), (2, 4): Z(n, n), (2, 5): Z(n, r),
        (3, 3): -gamma2 * ops.eye(q), (3, 4): cl.B.T @ S, (3, 5): cl.D.T,
        (4, 4): -ops.inv_sq(h_max) * S, (4, 5): Z(n, r),
        (5, 5): -ops.eye(r),
    }
    rows = [[upper[(i, j)] if j >= i else upper[(j, i)].T for j in range(6)] for i in range(6)]
    return ops.bmat(rows)


def vertex_omegas(plant, F, P, Q, R, S, h_max, gamma2, d=None, *, shift=None, ops: Ops = NUMPY):
    """Ω̂ at every vertex of ``plant`` (a :class:`jaxdelay.System`)."""
    return [omega(plant.vertex(i), F, P, Q, R, S, h_max, gamma2, d, shift=shift, ops=ops) for i in range(plant.n_vertices)]
