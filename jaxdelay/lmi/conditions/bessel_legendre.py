"""The split-interval Bessel–Legendre hierarchy for a time-varying delay, written once for every backend.

Setting (docs/theory.md, "The model"): ẋ = A_c x + A_h x(t−h(t)) + B_c w, z = C_c x + D_c w with 0 < h(t) ≤ h_M, and
ḣ ≤ d (one-sided), d_min ≤ ḣ ≤ d (two-sided) or any rate. Write α = h(t)/h_M ∈ (0, 1], x₀ = x(t),
x₁ = x(t−h(t)), x₂ = x(t−h_M), and L_k for the Legendre polynomials shifted to an interval [a, b]
(L_k(b) = 1, L_k(a) = (−1)^k). The two sub-intervals are I_a = [t−h(t), t] (length h(t)) and
I_b = [t−h_M, t−h(t)] (length h_M − h(t)); their Legendre means are
a_k = (1/h(t)) ∫_{I_a} L_k x and b_k = (1/(h_M − h(t))) ∫_{I_b} L_k x, k = 0 … N−1.

Integral bound (all forms). The derivative of h_M ∫_{−h_M}^0 ∫_{t+θ}^t ẋ'Sẋ is h_M² ẋ'Sẋ −
h_M ∫_{I_a} ẋ'Sẋ − h_M ∫_{I_b} ẋ'Sẋ. On each piece the Bessel–Legendre inequality of order N
(Seuret & Gouaisbaut, "Hierarchy of LMI conditions for the stability analysis of time-delay
systems", Systems & Control Letters 81, 2015, Lemma 3)

    (b − a) ∫_a^b ẋ'Sẋ ≥ Σ_{k=0}^{N} (2k+1) Ω_k' S Ω_k,   Ω_k = x(b) − (−1)^k x(a) − Σ_{i<k} γ_ki m_i,

(m_i the means of the piece, γ_ki = (2i+1)(1 − (−1)^{i+k})) bounds h_M ∫_{I_a} by η_a'S̃η_a/α and
h_M ∫_{I_b} by η_b'S̃η_b/(1−α), with η = [Ω_0; …; Ω_N] of the piece and S̃ = diag(S, 3S, …, (2N+1)S).
The reciprocally convex combination (Park, Ko & Jeong, "Reciprocally convex approach to stability of
systems with time-varying delays", Automatica 47, 2011, Theorem 1) joins them: for any X ((N+1)n square) with [[S̃, X], [X', S̃]] ⪰ 0,
η_a'S̃η_a/α + η_b'S̃η_b/(1−α) ≥ [η_a; η_b]'[[S̃, X], [X', S̃]][η_a; η_b] for α ∈ (0, 1); at α = 1
(h(t) = h_M) the piece I_b is empty, η_b = 0 on the trajectory, and the bound holds as well. This is
the split-interval step of Seuret & Gouaisbaut, "Stability of linear systems with time-varying delays
using Bessel–Legendre inequalities", IEEE Trans. Automatic Control 63(1):225–232, 2018, DOI
10.1109/TAC.2017.2730485: the order N on both sub-intervals, the slack sized (N+1)n.

Two-sided form (``d_min`` given: d_min ≤ ḣ ≤ d). Functional (the split state of the TAC 2018 paper)

    V = ξ'Pξ + ∫_{t−h(t)}^t x'Q x + ∫_{t−h_M}^{t−h(t)} x'Q₂ x + ∫_{t−h_M}^t x'R x + h_M ∫∫ ẋ'S ẋ,
    ξ = [x; α a_0; …; α a_{N−1}; (1−α) b_0; …; (1−α) b_{N−1}]   (= [x; ∫_{I_a} L_k x / h_M; ∫_{I_b} L_k x / h_M]).

Differentiating the moments of a moving interval (u = (s − a)/(b − a), ∂u/∂t = −(ȧ + u(ḃ − ȧ))/(b − a),
and u L_k'(u) = k L_k + Σ_{i<k} (2i+1) L_i =: Σ_{i≤k} c_ki L_i):

    h_M d(α a_k)/dt = x₀ − (−1)^k x₁ − Σ_{i<k} γ_ki a_i + ḣ [(−1)^k x₁ + Σ_{i<k} γ_ki a_i − Σ_{i≤k} c_ki a_i],
    h_M d((1−α) b_k)/dt = x₁ − (−1)^k x₂ − Σ_{i<k} γ_ki b_i + ḣ [−x₁ + Σ_{i≤k} c_ki b_i],

and the Q terms give x₀'Qx₀ + (1−ḣ) x₁'(Q₂ − Q)x₁ − x₂'Q₂x₂. So V̇ + z'z − γ²w'w ≤ ζ'Φ(α, ḣ)ζ with
ζ = [x₀, x₁, x₂, a_0 … a_{N−1}, b_0 … b_{N−1}, w] and the Schur rows of h_M² ẋ'Sẋ (block −S/h_M²)
and z'z (block −I). α enters only through ξ, which multiplies ξ̇ (free of α); ḣ enters only through
ξ̇ and the Q terms. Φ is therefore affine in α for fixed ḣ and affine in ḣ for fixed α (bilinear), and
negative definiteness at the four corners (α, ḣ) ∈ {0, 1} × {d_min, d} proves it on the whole box:
for fixed α, Φ(α, ḣ) is a convex combination of Φ(α, d_min) and Φ(α, d), and each of these is a
convex combination of two corners. :meth:`negative` returns the four corner matrices (two for N = 0,
which has no α). V ≥ 0 needs only P ≻ 0 and Q + R ≻ 0, Q₂ + R ≻ 0; Q, Q₂, R may be indefinite.

One-sided and any-rate forms (ḣ ≤ d or any ḣ). The split state above has ḣ in ξ̇ with ḣ unbounded
below, so these forms keep the state on the constant window [t−h_M, t] (Seuret & Gouaisbaut 2015,
eq. (9)): V = ξ'Pξ + ∫_{t−h(t)}^t x'Qx + ∫_{t−h_M}^t x'Rx + h_M ∫∫ ẋ'(S + U)ẋ with
ξ = [x; ν_0; ν_1; …; ν_{N−1}], ν_j = (1/h_M) ∫_{t−h_M}^t L_j x, whose derivatives
h_M dν_j/dt = x₀ − (−1)^j x₂ − Σ_{i<j} γ_ji ν_i contain no ḣ. V̇ does contain ḣ through the Q term,
−(1−ḣ) x₁'Qx₁: it is ⪯ −(1−d) x₁'Qx₁ for ḣ ≤ d because Q ≻ 0, which is why one bound suffices
(and why the any-rate form has no Q). ν_0 = α a_0 + (1−α) b_0 is affine in α; the higher ν_j are
polynomials of degree j + 1 in α in terms of the piece means, so they are kept as free entries of ζ,
related to x₀, x₂ by the full-window order-N inequality on U (N ≥ 2, Lemma 3 of the 2015 paper:
h_M ∫ ẋ'Uẋ ≥ Σ_{k≤N} (2k+1) Ω_k'UΩ_k with the ν's). Dropping their relation to the piece means is a
relaxation, so sound. In ξ̇ and in U's bound a free copy μ of ν_0 is used, and the identity
μ = α a_0 + (1 − α) b_0 is imposed by Finsler's lemma with a constant multiplier L (Φ(α) + L G(α) +
G(α)'L' with G(α)ζ = μ − α a_0 − (1−α) b_0; on ker G(α) the L term vanishes). ζ = [x₀, x₁, x₂,
a_0 … a_{N−1}, b_0 … b_{N−1}, μ, ν_1 … ν_{N−1}, w]. Φ is affine in α (α only in ξ's ν_0 and in G),
so the endpoints α ∈ {0, 1} prove it for every h(t) ∈ (0, h_M].

All h_M-dependence enters through the coefficients h_M⁻¹, h_M⁻², 1 − d (and ḣ/h_M, 1 − ḣ at the
two-sided corners), each its own cvxpy Parameter (a product of Parameters is not DPP).

Embedding (:meth:`BesselLegendreCondition.embed`, no solver), so the hierarchy is monotone by
construction. N = 0 with X = 0 is exactly Parlakci's Corollary 1 / Theorem 1 matrix Ω̂, so
``bessel-legendre-0`` ⊇ ``corollary1`` (``theorem1`` with Q kept). Order N → N + 1
(:func:`lift_order`, :func:`lift_two_sided`): the new ξ blocks get P ⊕ p_N, the slack X ⊕ 0 (the new
Ω_{N+1} of η_a, η_b weighted by 0 across the pieces), and in the one-sided form U = δS for 1 → 2
(order N + 1's bound of U is order N's minus (2N+3)Ω_{N+1}'UΩ_{N+1} ⪯ 0) and L padded with zero rows
for the new entries of ζ. With p_N = 0 the new matrix is the old one (on the old variables) minus the
new RCC diagonal terms (2N+3)(Ω_{N+1}^a'SΩ_{N+1}^a + Ω_{N+1}^b'SΩ_{N+1}^b), definite in the new means
a_N, b_N (their coefficient in Ω_{N+1} is −γ_{N+1,N} = −2(2N+1)), and the U term, definite in ν_N;
hence negative definite; p_N > 0 and U ≻ 0 are perturbations of order δ (relative to S), and the
caller keeps the first δ of a decade ladder the exact verifier accepts. One-sided → two-sided
(:func:`split_two_sided`, N ≤ 1; for N ≥ 2 via order 1 and :func:`lift_two_sided`): with T summing
the two split blocks back into ν_0 (ξ_old = T ξ_new), P_new = T'P_old T + δ h_M K'SK and Q₂ = δS;
with δ = 0 the corner ḣ = d is the one-sided matrix and the corner ḣ = d_min is it minus
(d − d_min) x₁'Qx₁. For N ≤ 1 the one-sided and two-sided matrices are those of issue 11's
formulation (:mod:`.legacy_bessel_legendre`), so ``wirtinger`` is unchanged.
"""
from __future__ import annotations

import dataclasses
from typing import ClassVar

import numpy as np

from ..._system import closed_loop
from ...errors import InputError
from ._base import Condition, LKVar, _with_rate_terms, parse_order, register
from ._ops import NUMPY


def gamma_coef(j: int, i: int) -> int:
    """γ_ji of the Legendre derivative: L_j' = Σ_{i<j} γ_ji L_i on a unit interval (×1/length)."""
    return (2 * i + 1) * (1 - (-1) ** (i + j))


def u_dlegendre_coef(k: int, i: int) -> int:
    """c_ki of u L_k'(u) = Σ_{i≤k} c_ki L_i(u) on [0, 1]: k for i = k, 2i + 1 for i < k ((1 + x) P_k'(x)
    = k P_k + Σ_{i<k} (2i+1) P_i, from P_k' = Σ_{k−i odd} (2i+1) P_i and x P_k' = k P_k + Σ_{k−i even, i<k} (2i+1) P_i)."""
    return k if i == k else (2 * i + 1 if i < k else 0)


class _Layout:
    """Block offsets of ζ (module docstring), then w, the S row and the z row; integer selectors."""

    def __init__(self, N: int, n: int, q: int, r: int, two_sided: bool):
        names = ["x0", "x1", "x2"] + [f"a{k}" for k in range(N)] + [f"b{k}" for k in range(N)]
        if not two_sided and N >= 2:
            names += ["mu"] + [f"nu{j}" for j in range(1, N)]
        self.state = names
        self.size = {k: n for k in names} | {"w": q, "s": n, "z": r}
        self.off, k = {}, 0
        for name in names + ["w", "s", "z"]:
            self.off[name] = k
            k += self.size[name]
        self.k, self.n = k, n

    def E(self, name: str) -> np.ndarray:
        out = np.zeros((self.size[name], self.k), dtype=int)
        o = self.off[name]
        out[:, o:o + self.size[name]] = np.eye(self.size[name], dtype=int)
        return out

    def zero(self, rows: int) -> np.ndarray:
        return np.zeros((rows, self.k), dtype=int)

    def nu(self, j: int) -> np.ndarray:
        """Selector of the full-window ν_j as it enters ξ̇ and U's bound (ν_0 is the free copy μ)."""
        return self.E("mu") if j == 0 else self.E(f"nu{j}")


def _he(A):
    return A + A.T


def _vstack(mats):
    return np.vstack(mats)


def piece_omegas(lay: _Layout, N: int, piece: str) -> list[np.ndarray]:
    """Ω_0 … Ω_N of one sub-interval as selectors: piece "a" = [t−h(t), t], "b" = [t−h_M, t−h(t)]."""
    hi, lo = ("x0", "x1") if piece == "a" else ("x1", "x2")
    out = []
    for k in range(N + 1):
        out.append(lay.E(hi) - (-1) ** k * lay.E(lo)
                   - sum((gamma_coef(k, i) * lay.E(f"{piece}{i}") for i in range(k)), lay.zero(lay.n)))
    return out


def _xi_one_sided(lay: _Layout, N: int, alpha, P, Pi_A, coef):
    """He(ξ'P ξ̇) on the constant window: ξ = [x; ν_0; ν_1 …], ν_0 = α a_0 + (1−α) b_0 in ξ, μ in ξ̇ (N ≥ 2)."""
    n = lay.n
    xi = [lay.E("x0")]
    if N >= 1:
        xi.append(alpha * lay.E("a0") + (1 - alpha) * lay.E("b0"))
    xi += [lay.E(f"nu{j}") for j in range(1, N)]
    Xi = _vstack(xi)
    k = len(xi)
    top = np.zeros((k * n, n), dtype=int)
    top[:n] = np.eye(n, dtype=int)
    PdXi = P @ (top @ Pi_A)
    if N >= 1:
        C = _vstack([lay.E("x0") - (-1) ** j * lay.E("x2")
                     - sum((gamma_coef(j, i) * lay.nu(i) for i in range(j)), lay.zero(n)) for j in range(N)])
        rest = np.zeros((k * n, N * n), dtype=int)
        rest[n:] = np.eye(N * n, dtype=int)
        PdXi = PdXi + coef["h_inv"] * (P @ (rest @ C))
    return _he(Xi.T @ PdXi)


def _xi_two_sided(lay: _Layout, N: int, alpha, P, Pi_A, coef, corner: str):
    """He(ξ'P ξ̇) of the split state ξ = [x; α a_0 …; (1−α) b_0 …] at ḣ = the corner's (module docstring)."""
    n = lay.n
    xi = [lay.E("x0")] + [alpha * lay.E(f"a{k}") for k in range(N)] + [(1 - alpha) * lay.E(f"b{k}") for k in range(N)]
    Xi = _vstack(xi)
    K = len(xi)
    top = np.zeros((K * n, n), dtype=int)
    top[:n] = np.eye(n, dtype=int)
    PdXi = P @ (top @ Pi_A)
    if N >= 1:
        E = lay.E
        z = lay.zero(n)
        # the ḣ-free part and the ḣ part of h_M d(α a_k)/dt, h_M d((1−α) b_k)/dt, k = 0 … N−1
        free = [E("x0") - (-1) ** k * E("x1") - sum((gamma_coef(k, i) * E(f"a{i}") for i in range(k)), z) for k in range(N)]
        free += [E("x1") - (-1) ** k * E("x2") - sum((gamma_coef(k, i) * E(f"b{i}") for i in range(k)), z) for k in range(N)]
        rate = [(-1) ** k * E("x1") + sum(((gamma_coef(k, i) - u_dlegendre_coef(k, i)) * E(f"a{i}") for i in range(k)), z)
                - k * E(f"a{k}") for k in range(N)]
        rate += [-E("x1") + sum((u_dlegendre_coef(k, i) * E(f"b{i}") for i in range(k + 1)), z) for k in range(N)]
        rest = np.zeros((K * n, 2 * N * n), dtype=int)
        rest[n:] = np.eye(2 * N * n, dtype=int)
        PdXi = PdXi + coef["h_inv"] * (P @ (rest @ _vstack(free)))
        PdXi = PdXi + coef["hdot_h_inv_" + corner] * (P @ (rest @ _vstack(rate)))
    return _he(Xi.T @ PdXi)


def _rcc_terms(lay: _Layout, N: int, S, X, ops):
    """−[η_a; η_b]'[[S̃, X], [X', S̃]][η_a; η_b]: order-N Bessel–Legendre on each piece + RCC."""
    H = _vstack(piece_omegas(lay, N, "a") + piece_omegas(lay, N, "b"))
    return -(H.T @ rcc_matrix(N, S, X, ops) @ H)


def s_tilde(N: int, S, ops):
    """S̃ = diag(S, 3S, …, (2N+1)S)."""
    if N == 0:
        return S
    n = S.shape[-1]
    return ops.bmat([[(2 * i + 1) * S if i == j else ops.zeros(n, n) for j in range(N + 1)] for i in range(N + 1)])


def rcc_matrix(N: int, S, X, ops):
    """[[S̃, X], [X', S̃]], which must be ⪰ 0 for the reciprocally convex combination."""
    St = s_tilde(N, S, ops)
    return ops.bmat([[St, X], [X.T, St]])


def _full_window_terms(lay: _Layout, N: int, U):
    """−Σ_{k=0}^{N} (2k+1) Ω_k'UΩ_k: order-N Bessel–Legendre on [t−h_M, t] with the ν's (N ≥ 2)."""
    out = 0
    for k in range(N + 1):
        K = lay.E("x0") - (-1) ** k * lay.E("x2") - sum((gamma_coef(k, i) * lay.nu(i) for i in range(k)), lay.zero(lay.n))
        out = out - (2 * k + 1) * (K.T @ U @ K)
    return out


def bl_matrix(vertex, F, lk, coef, gamma2, alpha, N: int, rate_bound: bool, *, shift=None, ops=NUMPY, corner=None,
              rcc: bool = True):
    """The order-N matrix Φ at one vertex and one α (module docstring); the condition is Φ ≺ 0.

    ``corner`` ("d" or "d_min"): the two-sided form at ḣ = d or ḣ = d_min; None: the one-sided
    (``rate_bound``) or any-rate form. Block order: ζ of the module docstring, then w, the S row, z.
    ``rcc`` False leaves out the bound of −h_M ∫ ẋ'Sẋ over the two pieces (the reciprocally convex
    terms) for a family that bounds it otherwise (:mod:`.free_matrix`).
    """
    cl = closed_loop(vertex, F)
    n, q, r = cl.A.shape[-1], cl.B.shape[-1], cl.C.shape[-2]
    two = corner is not None
    lay = _Layout(N, n, q, r, two)
    E0, E1, E2, Ew, Es, Ez = (lay.E(k) for k in ("x0", "x1", "x2", "w", "s", "z"))
    P, R, S = lk["P"], lk["R"], lk["S"]
    Pi_A = cl.A @ E0 + cl.Ah @ E1 + cl.B @ Ew
    Pi_z = cl.C @ E0 + cl.D @ Ew
    if cl.Ch is not None:  # a delayed measurement puts D_u F C_yh x(t−h) in z
        Pi_z = Pi_z + cl.Ch @ E1
    full = not two and N >= 2
    W = S + lk["U"] if full else S
    if two:
        M = _xi_two_sided(lay, N, alpha, P, Pi_A, coef, corner)
    else:
        M = _xi_one_sided(lay, N, alpha, P, Pi_A, coef)
    M = M + E0.T @ R @ E0 - E2.T @ R @ E2
    if rcc:
        M = M + _rcc_terms(lay, N, S, lk["X"], ops)
    if two:  # (1 − ḣ) x₁'(Q₂ − Q) x₁ at this corner's ḣ
        c = coef["one_minus_" + corner]
        M = M + E0.T @ lk["Q"] @ E0 + c * (E1.T @ (lk["Q2"] - lk["Q"]) @ E1) - E2.T @ lk["Q2"] @ E2
    elif rate_bound:
        M = M + E0.T @ lk["Q"] @ E0 - coef["one_minus_d"] * (E1.T @ lk["Q"] @ E1)
    if shift is not None:
        M = M - shift * (E0.T @ P[..., :n, :n] @ E0)
    if full:
        M = M + _full_window_terms(lay, N, lk["U"])
        G = lay.E("mu") - alpha * lay.E("a0") - (1 - alpha) * lay.E("b0")
        Est = _vstack([lay.E(k) for k in lay.state])
        M = M + _he(Est.T @ lk["L"] @ G)
    M = M - coef["h_inv2"] * (Es.T @ W @ Es) + _he(Es.T @ (W @ Pi_A))
    M = M - Ez.T @ Ez + _he(Ez.T @ Pi_z) - gamma2 * (Ew.T @ Ew)
    return M


# ---------------------------------------------------------------------------------------------
# embedding (module docstring, Embedding)


def _pad_blocks(M: np.ndarray, n: int, old: list[str], new: list[str], fill: dict | None = None) -> np.ndarray:
    """``M`` indexed by the n-blocks ``old`` re-indexed by ``new`` (a superset): zero blocks for the new
    names, ``fill[name]`` on their diagonal when given."""
    pos = {k: i for i, k in enumerate(old)}
    out = np.zeros((len(new) * n, len(new) * n))
    for i, a in enumerate(new):
        for j, b in enumerate(new):
            if a in pos and b in pos:
                out[i * n:(i + 1) * n, j * n:(j + 1) * n] = M[pos[a] * n:(pos[a] + 1) * n, pos[b] * n:(pos[b] + 1) * n]
    for name, B in (fill or {}).items():
        i = new.index(name)
        out[i * n:(i + 1) * n, i * n:(i + 1) * n] = B
    return out


def _pad_X(X: np.ndarray, n: int) -> np.ndarray:
    k = X.shape[0]
    out = np.zeros((k + n, k + n))
    out[:k, :k] = X
    return out


def lift_order(lk: dict, N: int, h_max: float, delta: float) -> dict:
    """A one-sided / any-rate order-N certificate's LK matrices (floats) as order N + 1's."""
    S = np.asarray(lk["S"], float)
    n = S.shape[0]
    out = dict(lk)
    out["X"] = _pad_X(np.asarray(lk["X"], float), n)
    xi_old = ["x"] + (["nu0"] if N >= 1 else []) + [f"nu{j}" for j in range(1, N)]
    xi_new = ["x", "nu0"] + [f"nu{j}" for j in range(1, N + 1)]
    if N == 0:
        new = delta * h_max * S
    elif N == 1:
        out["U"] = delta * S
        new = 0.1 * delta * h_max * S  # its cross term δ h_M⁻¹ p_N stays below the new diagonal δ·180 S
    else:
        new = delta * h_max * np.asarray(lk["U"], float)
    out["P"] = _pad_blocks(np.asarray(lk["P"], float), n, xi_old, xi_new, {xi_new[-1]: new})
    if N + 1 >= 2:
        st_new = _Layout(N + 1, n, 0, 0, False).state
        L = np.zeros((len(st_new) * n, n))
        if N >= 2:
            st_old = _Layout(N, n, 0, 0, False).state
            Lo = np.asarray(lk["L"], float)
            for i, name in enumerate(st_old):
                j = st_new.index(name)
                L[j * n:(j + 1) * n] = Lo[i * n:(i + 1) * n]
        out["L"] = L
    return out


def _two_sided_xi(N: int) -> list[str]:
    return ["x"] + [f"a{k}" for k in range(N)] + [f"b{k}" for k in range(N)]


def lift_two_sided(lk: dict, N: int, h_max: float, delta: float) -> dict:
    """A two-sided order-N certificate's LK matrices (floats) as order N + 1's: P ⊕ δ h_M S on the new
    blocks α a_N, (1−α) b_N, X ⊕ 0."""
    S = np.asarray(lk["S"], float)
    n = S.shape[0]
    out = dict(lk)
    out["X"] = _pad_X(np.asarray(lk["X"], float), n)
    p = delta * h_max * S
    out["P"] = _pad_blocks(np.asarray(lk["P"], float), n, _two_sided_xi(N), _two_sided_xi(N + 1), {f"a{N}": p, f"b{N}": p})
    return out


def window_coefficients(cond, h_max, d, ops) -> dict:
    """The scalar coefficients of a split-window condition (Bessel–Legendre, free-matrix): 1/h, 1/h², 1 − d, and
    for the two-sided form 1 − d_min and ḣ/h at both rate bounds."""
    h = ops.num(h_max)
    coef = {"h_inv": 1 / h, "h_inv2": 1 / (h * h)}
    if cond.rate_bound:
        coef["one_minus_d"] = 1 - ops.num(d)
    if cond.two_sided:
        dm, dd = ops.num(cond.d_min), ops.num(d)
        coef["one_minus_d_min"] = 1 - dm
        coef["hdot_h_inv_d"] = dd / h
        coef["hdot_h_inv_d_min"] = dm / h
    return coef


def window_positive(cond, lk) -> list:
    """The positivity blocks of a split-window condition's functional: its positive variables, and for the
    two-sided form V ≥ 0 on both windows, ∫_{t−h(t)}^t x'(Q + R)x + ∫_{t−h_M}^{t−h(t)} x'(Q₂ + R)x."""
    out = [(v.name, lk[v.name]) for v in cond.variables() if v.positive]
    if cond.two_sided:
        out += [("Q+R", lk["Q"] + lk["R"]), ("Q2+R", lk["Q2"] + lk["R"])]
    return out


def split_two_sided(lk: dict, N: int, h_max: float, delta: float) -> dict:
    """A one-sided order-N certificate's LK matrices (floats, N ≤ 1) as the two-sided form's: P over
    [x; α a_0; (1−α) b_0] is T'P T + δ h_M K'SK, where T sums the two split blocks back into ν_0 and
    K = [0, I, −I] picks the direction T loses; Q₂ = δ S."""
    if N > 1:
        raise ValueError("split_two_sided: the one-sided form of order >= 2 has full-window moments the "
                         "two-sided form does not carry (embed from order 1 and lift_two_sided)")
    S = np.asarray(lk["S"], float)
    n = S.shape[0]
    out = {k: v for k, v in lk.items() if k not in ("U", "L")}
    out["Q2"] = delta * S
    if N == 1:
        P = np.asarray(lk["P"], float)
        T = np.zeros((2 * n, 3 * n))
        T[:n, :n] = np.eye(n)
        T[n:, n:2 * n] = T[n:, 2 * n:] = np.eye(n)
        K = np.zeros((n, 3 * n))
        K[:, n:2 * n], K[:, 2 * n:] = np.eye(n), -np.eye(n)
        out["P"] = T.T @ P @ T + delta * h_max * (K.T @ S @ K)
    return out


@register
@dataclasses.dataclass(frozen=True)
class BesselLegendreCondition(Condition):
    """``bessel-legendre-N``: the split-interval order-N condition of the module docstring (N = 0
    Jensen with the reciprocally convex combination, N = 1 Wirtinger). Rate-bounded (Q, ḣ ≤ d) when d
    is given, any delay rate otherwise, two-sided with ``d_min``."""

    order: int = 1
    family: ClassVar[str] = "bessel-legendre"
    supports_d_min: ClassVar[bool] = True

    @property
    def name(self) -> str:
        return f"bessel-legendre-{self.order}"

    @classmethod
    def names_accepted(cls):
        return ("bessel-legendre-N",)

    @classmethod
    def parse(cls, name, *, dof, d, source=None, field="condition"):
        N = parse_order(name, "bessel-legendre")
        if N is None:
            if name.startswith("bessel-legendre"):
                raise InputError(f"{name!r}: the order must be a non-negative integer, as in bessel-legendre-2", source, field)
            return None
        return cls(rate_bound=d is not None, dof=dof, order=N)

    def for_data(self, data):
        """The legacy formulation (:mod:`.legacy_bessel_legendre`) for a certificate file of issue 11's
        ``bessel-legendre-N`` (N ≥ 2 with X of 2n × 2n: the slack of this hierarchy is (N+1)n square)."""
        try:
            xs, ss = np.shape(data.get("X")), np.shape(data.get("S"))
        except (TypeError, ValueError):
            return self
        if self.order >= 2 and len(xs) == 2 and len(ss) == 2 and ss[0] > 0 and xs[0] == 2 * ss[0]:
            from .legacy_bessel_legendre import LegacyBesselLegendreCondition

            return LegacyBesselLegendreCondition(rate_bound=self.rate_bound, dof=self.dof, d_min=self.d_min, order=self.order)
        return self

    def variables(self):
        N = self.order
        if self.two_sided:  # module docstring, Two-sided form: Q, Q₂, R need only Q + R, Q₂ + R ≻ 0
            k = 2 * N + 1
            return (LKVar("P", k, k), LKVar("Q", positive=False), LKVar("Q2", positive=False), LKVar("R", positive=False),
                    LKVar("S"), LKVar("X", N + 1, N + 1, symmetric=False, positive=False))
        out = [LKVar("P", N + 1, N + 1)] + ([LKVar("Q")] if self.rate_bound else []) + [LKVar("R"), LKVar("S")]
        out.append(LKVar("X", N + 1, N + 1, symmetric=False, positive=False))
        if N >= 2:
            out += [LKVar("U"), LKVar("L", 3 * N + 3, 1, symmetric=False, positive=False)]
        return tuple(out)

    def coefficients(self, h_max, d, ops):
        return window_coefficients(self, h_max, d, ops)

    def coefficient_signs(self):
        return {"h_inv": True, "h_inv2": True, "one_minus_d": False}

    def positive(self, lk, ops):
        return window_positive(self, lk) + [("RCC", rcc_matrix(self.order, lk["S"], lk["X"], ops))]

    def level(self):
        return self.order

    def embed(self, lk, source, *, h_max, delta):
        """``source``'s certificate as this condition's (module docstring, Embedding): the paper's or
        Bessel–Legendre of order ≤ N, one-sided into one-sided (:func:`lift_order` once per order);
        into the two-sided form: a two-sided source of order ≤ N with d_min at most ours
        (:func:`lift_two_sided`), or a one-sided source of order ≤ 1 (:func:`split_two_sided`, then
        :func:`lift_two_sided`). None otherwise (another controller kind, a stronger source, a
        rate-bounded source for an any-rate target, a two-sided source for a one-sided target)."""
        if source.dof != self.dof:
            return None
        lev = source.level()
        if source.two_sided:
            if not (isinstance(source, BesselLegendreCondition) and self.two_sided and self.d_min >= source.d_min
                    and source.order <= self.order):
                return None
            out = {k: np.asarray(v, float) for k, v in lk.items() if v is not None}
            for N in range(source.order, self.order):
                out = lift_two_sided(out, N, h_max, delta)
            return {v.name: out[v.name] for v in self.variables()}
        if self.two_sided:
            if lev is None or lev > 1:
                return None
            base = dataclasses.replace(self, order=min(self.order, 1)).one_sided()
            one = base.embed(lk, source, h_max=h_max, delta=delta)
            if one is None:
                return None
            out = split_two_sided(one, base.order, h_max, delta)
            for N in range(base.order, self.order):
                out = lift_two_sided(out, N, h_max, delta)
            return {v.name: out[v.name] for v in self.variables()}
        if lev is None or lev > self.order or (source.rate_bound and not self.rate_bound):
            return None
        out = _with_rate_terms(self, lk, source, delta)
        if lev < 0:
            out["X"] = np.zeros_like(out["S"])
        for N in range(max(lev, 0), self.order):
            out = lift_order(out, N, h_max, delta)
        return {v.name: out[v.name] for v in self.variables()}

    def alphas(self) -> tuple[int, ...]:
        """The endpoints checked: the matrix does not depend on α for N = 0."""
        return (0,) if self.order == 0 else (0, 1)

    def corners(self) -> tuple[tuple[int, str | None], ...]:
        """The (α, ḣ) points checked: α ∈ :meth:`alphas`, and ḣ ∈ {d_min, d} for the two-sided form."""
        rates = ("d_min", "d") if self.two_sided else (None,)
        return tuple((a, c) for a in self.alphas() for c in rates)

    def negative(self, vertex, F, lk, coef, gamma2, *, shift=None, ops=NUMPY):
        out = []
        for a, c in self.corners():
            parts = ([f"alpha={a}"] if len(self.alphas()) > 1 else []) + ([f"hdot={c}"] if c else [])
            label = f"Omega({','.join(parts)})" if parts else "Omega"
            out.append((label, bl_matrix(vertex, F, lk, coef, gamma2, a, self.order, self.rate_bound, shift=shift,
                                         ops=ops, corner=c)))
        return out

    def proof_notes(self):
        notes = ["the reciprocally convex combination needs [[S~, X], [X', S~]] >= 0: checked as the block 'RCC'"]
        if self.two_sided:
            what = "alpha = h(t)/h_max and in the delay rate" if self.order >= 1 else "the delay rate"
            notes.append(f"{self.name}, two-sided ({self.d_min:g} <= dh/dt <= d): the matrix is affine in {what} "
                         "separately, so negative definiteness at every corner (alpha in {0, 1}) x (dh/dt in {d_min, d}), "
                         "all checked at every vertex, proves it on the whole box (for fixed alpha it is a convex "
                         "combination of its values at the two rates, each a convex combination of two corners)")
            notes.append("two-sided: V >= 0 needs Q + R > 0 and Q2 + R > 0 (checked as the blocks 'Q+R', 'Q2+R'); "
                         "Q, Q2 and R themselves may be indefinite")
            return notes
        if self.order >= 1:
            notes.append(f"{self.name}: the matrix is affine in alpha = h(t)/h_max, so negative definiteness at "
                         "alpha = 0 and alpha = 1 (both checked at every vertex) proves it for every h(t) in (0, h_max]")
        return notes
