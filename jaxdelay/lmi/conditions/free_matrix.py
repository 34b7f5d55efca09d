"""The free-matrix-based integral inequality condition (``free-matrix``), written once for every backend.

Setting and notation as in :mod:`.bessel_legendre`: α = h(t)/h_M ∈ (0, 1], x₀ = x(t), x₁ = x(t−h(t)),
x₂ = x(t−h_M), a_0 = (1/h(t)) ∫_{t−h(t)}^t x and b_0 = (1/(h_M − h(t))) ∫_{t−h_M}^{t−h(t)} x the means of
x over the pieces I_a = [t−h(t), t] and I_b = [t−h_M, t−h(t)].

Inequality (H.-B. Zeng, Y. He, M. Wu, J. She, "Free-matrix-based integral inequality for stability
analysis of systems with time-varying delay", IEEE Trans. Automatic Control 60(10):2768–2772, 2015,
Lemma 1 as restated here and proved below, not checked against the source). For x differentiable on
[a, b], a symmetric W, ϖ = [x(b); x(a); (1/(b−a)) ∫_a^b x], any symmetric Z = [[Z₁₁, Z₁₂], [Z₁₂', Z₂₂]]
(6n square) and N = [N₁; N₂] (6n × n) with Ψ = [[Z, N], [N', W]] ⪰ 0,

    −∫_a^b ẋ'Wẋ ≤ ϖ'[(b − a)(Z₁₁ + Z₂₂/3) + He(N₁Π₁ + N₂Π₂)]ϖ,   Π₁ϖ = x(b) − x(a),
                                                                   Π₂ϖ = x(b) + x(a) − 2·mean.

Proof: with f(s) = (2s − a − b)/(b − a) (∫_a^b f = 0, ∫_a^b f² = (b − a)/3) and y(s) = [ϖ; f(s)ϖ; ẋ(s)],
0 ≤ ∫_a^b y'Ψy = ϖ'(b − a)(Z₁₁ + Z₂₂/3)ϖ + 2ϖ'N₁∫ẋ + 2ϖ'N₂∫fẋ + ∫ẋ'Wẋ, and ∫ẋ = Π₁ϖ,
∫fẋ = [fx]_a^b − (2/(b − a))∫x = Π₂ϖ (integration by parts). (The published lemma writes Π₂ with the
opposite sign; N₂ is free, so the two statements are the same.) The bound is affine in the length b − a:
no reciprocally convex step is needed to join the two pieces.

Use here. With W = h_M S on each piece, free matrices Z/h_M and N (a congruence by
diag(√h_M I, I/√h_M) of Ψ), the derivative of h_M ∫_{−h_M}^0 ∫_{t+θ}^t ẋ'Sẋ is bounded by

    h_M² ẋ'Sẋ + ϖ_a'[α(Z^a₁₁ + Z^a₂₂/3) + He(N^a₁Π₁ + N^a₂Π₂)]ϖ_a
              + ϖ_b'[(1 − α)(Z^b₁₁ + Z^b₂₂/3) + He(N^b₁Π₁ + N^b₂Π₂)]ϖ_b,

ϖ_a = [x₀; x₁; a_0], ϖ_b = [x₁; x₂; b_0], with Ψ_a = [[Z^a, N^a], [N^a', S]] ⪰ 0 and Ψ_b likewise (free of
h_M). At α = 1 the piece I_b is empty: its integral is 0, and with b_0 := x₁ (the limit of the mean)
Π₁ϖ_b = Π₂ϖ_b = 0, so the bound holds there too. The rest of V̇ is that of :func:`.bessel_legendre.bl_matrix`
of order 1 without its reciprocally convex terms (``rcc=False``):

- two-sided (d_min ≤ ḣ ≤ d): V = ξ'Pξ + ∫_{I_a} x'Qx + ∫_{I_b} x'Q₂x + ∫_{t−h_M}^t x'Rx + h_M∫∫ẋ'Sẋ,
  ξ = [x; ∫_{I_a} x/h_M; ∫_{I_b} x/h_M] = [x; α a_0; (1−α) b_0] (the functional of the paper's
  Theorem 1 as we implement it; that it is exactly the published one is not checked against the source);
  ξ̇ = [ẋ; (x₀ − (1−ḣ)x₁)/h_M; ((1−ḣ)x₁ − x₂)/h_M];
- one-sided (ḣ ≤ d) and any rate: the state on the constant window, ξ = [x; ν_0], ν_0 = (1/h_M)∫_{t−h_M}^t x
  = α a_0 + (1−α) b_0, h_M ν̇_0 = x₀ − x₂ (no ḣ); Q ≻ 0 gives −(1−ḣ)x₁'Qx₁ ≤ −(1−d)x₁'Qx₁; no Q for any rate.

Why the corner checks prove it. In V̇ + z'z − γ²w'w ≤ ζ'Φ(α, ḣ)ζ, ζ = [x₀, x₁, x₂, a_0, b_0, w] (and
the Schur rows of h_M² ẋ'Sẋ and z'z), α enters only through ξ (which multiplies ξ̇, free of α) and through
the weights α, 1 − α of the free-matrix bounds; ḣ enters only through ξ̇ and the Q terms (two-sided).
So Φ is affine in α (one-sided, any rate: Φ(α) = (1−α)Φ(0) + αΦ(1), checked at α ∈ {0, 1}) and, two-sided,
affine in α for fixed ḣ and in ḣ for fixed α: Φ(α, ḣ) is a convex combination of Φ(α, d_min) and Φ(α, d),
each a convex combination of two corners, so the four corners (α, ḣ) ∈ {0, 1} × {d_min, d} prove it on
the whole box. No reciprocally convex combination and no slack X: the bound itself is affine in h(t).

LK matrices: P (2n one-sided / any rate, 3n two-sided), Q (rate-bounded), Q₂ (two-sided), R, S (n × n),
Za, Zb (6n square, symmetric, not themselves definite), Na, Nb (6n × n). Positive: P, S, one-sided Q, R;
two-sided Q + R and Q₂ + R; and Psi_a, Psi_b (7n square).

Embedding (:meth:`FreeMatrixCondition.embed`, no solver): the paper's Theorem 1 / Corollary 1 (Jensen)
with P ⊕ δh_M S on [x; ν_0], N = [−Π₁'S; −3Π₂'S], Z = N S⁻¹ N' + δ(I₆ ⊗ S): the bound is then
(α − 2)(Π₁'SΠ₁ + 3Π₂'SΠ₂) + O(δ) ⪯ −Π₁'SΠ₁ − 3Π₂'SΠ₂ (the Wirtinger bound with 1/α replaced by 1), which
is the paper's Jensen term −Π₁'SΠ₁ plus a term ⪯ 0 and definite in a_0 (resp. b_0); any rate → ḣ ≤ d
with Q = δS; one-sided → two-sided with P summed back over the split blocks, as
:func:`.bessel_legendre.split_two_sided`; two-sided into a narrower box (larger d_min) unchanged.
"""
from __future__ import annotations

import dataclasses
from typing import ClassVar

import numpy as np

from ._base import Condition, LKVar, _with_rate_terms, register
from ._ops import NUMPY
from .bessel_legendre import _Layout, bl_matrix, split_two_sided, window_coefficients, window_positive


def _he(A):
    return A + A.T


def fmb_terms(lay: _Layout, alpha, lk, ops=NUMPY):
    """The free-matrix bounds of −h_M ∫ ẋ'Sẋ over both pieces (module docstring), as a matrix on ζ.

    Parameters
    ----------
    lay : the block layout of ζ (order 1; :class:`.bessel_legendre._Layout`).
    alpha : h(t)/h_M (0 or 1 at the corners; any value in [0, 1] evaluates the affine matrix there).
    lk : mapping with ``Za``, ``Na``, ``Zb``, ``Nb``.
    ops : the backend (unused: the selectors are integer arrays, the rest is ``@``, ``+``, ``*``).

    Returns
    -------
    matrix of the order of ζ
    """
    n = lay.n
    out = 0
    for piece, weight, (hi, lo, mean) in (("a", alpha, ("x0", "x1", "a0")), ("b", 1 - alpha, ("x1", "x2", "b0"))):
        E = np.vstack([lay.E(hi), lay.E(lo), lay.E(mean)])
        pi1 = lay.E(hi) - lay.E(lo)
        pi2 = lay.E(hi) + lay.E(lo) - 2 * lay.E(mean)
        Z, N = lk["Z" + piece], lk["N" + piece]
        zbar = Z[:3 * n, :3 * n] + Z[3 * n:, 3 * n:] / 3
        out = out + weight * (E.T @ zbar @ E) + _he(E.T @ N[:3 * n] @ pi1 + E.T @ N[3 * n:] @ pi2)
    return out


def psi(Z, N, S, ops):
    """Ψ = [[Z, N], [N', S]], which must be ⪰ 0 for the free-matrix-based inequality.

    Parameters
    ----------
    Z, N, S : the piece's free matrices and S.
    ops : the backend.

    Returns
    -------
    matrix (7n square)
    """
    return ops.bmat([[Z, N], [N.T, S]])


def _pi(n: int):
    """Π₁, Π₂ as n × 3n matrices on ϖ = [x(b); x(a); mean]."""
    eye = np.eye(n)
    return np.hstack([eye, -eye, 0 * eye]), np.hstack([eye, eye, -2 * eye])


def wirtinger_choice(S, delta: float):
    """(Z, N) giving the bound (α − 2)(Π₁'SΠ₁ + 3Π₂'SΠ₂) + O(δ) on a piece, with Ψ ≻ 0 (module docstring).

    Parameters
    ----------
    S : array (n × n), positive definite.
    delta : size of the perturbation δ(I₆ ⊗ S) that makes Ψ definite.

    Returns
    -------
    (array 6n × 6n, array 6n × n)
    """
    S = np.asarray(S, float)
    n = S.shape[0]
    p1, p2 = _pi(n)
    N = -np.vstack([p1.T @ S, 3 * p2.T @ S])
    Z = N @ np.linalg.solve(S, N.T) + delta * np.kron(np.eye(6), S)
    return 0.5 * (Z + Z.T), N


@register
@dataclasses.dataclass(frozen=True)
class FreeMatrixCondition(Condition):
    """``free-matrix``: the free-matrix-based integral inequality of Zeng, He, Wu & She (2015) on both
    sub-intervals, no reciprocally convex step (module docstring). Rate-bounded (Q, ḣ ≤ d) when d is
    given, any delay rate otherwise, two-sided (d_min ≤ ḣ ≤ d, the split state) with ``d_min``."""

    family: ClassVar[str] = "free-matrix"
    supports_d_min: ClassVar[bool] = True

    @property
    def name(self) -> str:
        return "free-matrix"

    @classmethod
    def names_accepted(cls):
        return ("free-matrix",)

    @classmethod
    def parse(cls, name, *, dof, d, source=None, field="condition"):
        if name != "free-matrix":
            return None
        return cls(rate_bound=d is not None, dof=dof)

    def variables(self):
        free = (LKVar("Za", 6, 6, positive=False), LKVar("Na", 6, 1, symmetric=False, positive=False),
                LKVar("Zb", 6, 6, positive=False), LKVar("Nb", 6, 1, symmetric=False, positive=False))
        if self.two_sided:
            return (LKVar("P", 3, 3), LKVar("Q", positive=False), LKVar("Q2", positive=False), LKVar("R", positive=False),
                    LKVar("S")) + free
        return (LKVar("P", 2, 2),) + ((LKVar("Q"),) if self.rate_bound else ()) + (LKVar("R"), LKVar("S")) + free

    def coefficients(self, h_max, d, ops):
        return window_coefficients(self, h_max, d, ops)

    def coefficient_signs(self):
        return {"h_inv": True, "h_inv2": True, "one_minus_d": False}

    def positive(self, lk, ops):
        return window_positive(self, lk) + [("Psi_a", psi(lk["Za"], lk["Na"], lk["S"], ops)), ("Psi_b", psi(lk["Zb"], lk["Nb"], lk["S"], ops))]

    def corners(self) -> tuple[tuple[int, str | None], ...]:
        """The (α, ḣ) points checked: α ∈ {0, 1}, and ḣ ∈ {d_min, d} for the two-sided form.

        Returns
        -------
        tuple of (int, str or None)
        """
        rates = ("d_min", "d") if self.two_sided else (None,)
        return tuple((a, c) for a in (0, 1) for c in rates)

    def matrix(self, vertex, F, lk, coef, gamma2, alpha, corner=None, *, shift=None, ops=NUMPY):
        """Φ at one vertex, α and (two-sided) corner ḣ ∈ {"d_min", "d"} (module docstring).

        Parameters
        ----------
        vertex, F, lk, coef, gamma2, shift, ops : as for :meth:`negative`.
        alpha : h(t)/h_M; the matrix is affine in it.
        corner : "d", "d_min" (two-sided) or None.

        Returns
        -------
        matrix
        """
        n = np.shape(vertex.A)[-1]
        q, r = np.shape(vertex.Bw)[-1], np.shape(vertex.Cz)[-2]
        two = corner is not None
        M = bl_matrix(vertex, F, lk, coef, gamma2, alpha, 1, self.rate_bound, shift=shift, ops=ops, corner=corner,
                      rcc=False)
        return M + fmb_terms(_Layout(1, n, q, r, two), alpha, lk, ops)

    def negative(self, vertex, F, lk, coef, gamma2, *, shift=None, ops=NUMPY):
        out = []
        for a, c in self.corners():
            label = f"Omega(alpha={a}" + (f",hdot={c})" if c else ")")
            out.append((label, self.matrix(vertex, F, lk, coef, gamma2, a, c, shift=shift, ops=ops)))
        return out

    def embed(self, lk, source, *, h_max, delta):
        """``source``'s certificate as this condition's (module docstring, Embedding): this family with a
        wider rate setting, or the paper's Theorem 1 / Corollary 1 (Jensen). None otherwise (another
        controller kind, Wirtinger or Bessel–Legendre with their reciprocally convex slack, a
        rate-bounded source for an any-rate target, a two-sided source for a one-sided target or a
        wider box)."""
        if source.dof != self.dof or (source.rate_bound and not self.rate_bound):
            return None
        if source.two_sided:
            if not (isinstance(source, FreeMatrixCondition) and self.two_sided and self.d_min >= source.d_min):
                return None
            return {v.name: np.asarray(lk[v.name], float) for v in self.variables()}
        if isinstance(source, FreeMatrixCondition):
            out = _with_rate_terms(self, lk, source, delta)
        elif source.level() == -1:  # the paper's: Jensen on both pieces
            out = _with_rate_terms(self, lk, source, delta)
            S = out["S"]
            n = S.shape[0]
            P = np.zeros((2 * n, 2 * n))
            P[:n, :n], P[n:, n:] = out["P"], delta * h_max * S
            out["P"] = P
            out["Za"], out["Na"] = wirtinger_choice(S, delta)
            out["Zb"], out["Nb"] = out["Za"].copy(), out["Na"].copy()
        else:
            return None
        if self.two_sided:
            out = split_two_sided(out, 1, h_max, delta)
        return {v.name: out[v.name] for v in self.variables()}

    def proof_notes(self):
        notes = ["free-matrix: the free-matrix-based inequality needs Psi = [[Z, N], [N', S]] >= 0 on each piece: "
                 "checked as the blocks 'Psi_a', 'Psi_b'"]
        if self.two_sided:
            notes.append(f"free-matrix, two-sided ({self.d_min:g} <= dh/dt <= d): the matrix is affine in alpha = "
                         "h(t)/h_max and in the delay rate separately, so negative definiteness at every corner "
                         "(alpha in {0, 1}) x (dh/dt in {d_min, d}), all checked at every vertex, proves it on the whole "
                         "box; V >= 0 needs Q + R > 0 and Q2 + R > 0 (checked as 'Q+R', 'Q2+R')")
        else:
            notes.append("free-matrix: the matrix is affine in alpha = h(t)/h_max (the bound itself is affine in h(t), "
                         "no reciprocally convex step), so negative definiteness at alpha = 0 and alpha = 1 (both "
                         "checked at every vertex) proves it for every h(t) in (0, h_max]")
        return notes
