"""A structured KKT solver for CVXOPT's ``conelp``: the normal equations from the LMIs' Kronecker structure.

CVXOPT's Cholesky KKT solver (``kktsolver="chol"``) scales every column of a dense G by the block scalings and
forms H = Gᵀ W⁻¹ W⁻ᵀ G by one Gram product: p columns of k² rows per PSD block of order k, ~p k³ for the scaling
and p² k² for the product (p unknowns). In a fixed-gain SDP each LK matrix X (r × c) enters block k as
sym(Σ_t L_t X R_tᵀ) with a few thin factors L_t (k × r), R_t (k × c): the builder says so, and
:func:`trace_blocks` reads the factors off it by running it on :class:`Lin` (a linear expression that keeps
them). Then, with Z = W⁻¹W⁻ᵀ's matrix in block k, the entry of H between the unit matrices E_ij of X and E_kl
of Y is

    ½ Σ_{t,u} (R_tᵀ Z L'_u)_{jk} (R'_uᵀ Z L_t)_{li} + (R_tᵀ Z R'_u)_{jl} (L'_uᵀ Z L_t)_{ki},

products of small Grams of the Z-weighted factors: per pair of LK matrices one matrix product with an inner
dimension of (terms × terms), not of k². The scalar unknowns (γ²) and anything the trace does not cover stay
dense columns. G itself is applied from the factors too (no dense G: the memory is H's).
"""
from __future__ import annotations

import contextlib
import functools
import math
import time

import numpy as np
import scipy.sparse as sp


class Lin:
    """A matrix linear in named unknown matrices, Σ_t L_t X_t R_tᵀ (constants dropped): what a builder written
    with ``@``, ``+``, ``*``, ``.T``, slices and block assembly makes of its unknowns, with the factors kept.

    Parameters
    ----------
    shape : tuple of int
        (rows, columns).
    terms : list of (str, ndarray, ndarray, bool)
        (unknown, L, R, transposed): L X Rᵀ, or L Xᵀ Rᵀ when ``transposed``.
    symmetric : mapping of str to bool
        Which unknowns are symmetric (X' = X: a transpose only swaps the factors).
    """

    __array_ufunc__ = None  # NumPy operators defer to Lin's reflected methods

    def __init__(self, shape, terms, symmetric):
        self.shape, self.terms, self.symmetric = tuple(shape), terms, symmetric

    @classmethod
    def unknown(cls, name, shape, symmetric):
        r, c = shape
        return cls(shape, [(name, np.eye(r), np.eye(c), False)], {name: symmetric})

    ndim = 2

    def _new(self, shape, terms, other=None):
        sym = dict(self.symmetric) if other is None else {**self.symmetric, **other.symmetric}
        return Lin(shape, terms, sym)

    def __add__(self, other):
        if isinstance(other, Lin):
            if other.shape != self.shape:
                raise TypeError("Lin: shapes differ in a sum")
            return self._new(self.shape, self.terms + other.terms, other)
        if np.ndim(other) > 0 and np.shape(other) != self.shape:
            raise TypeError("Lin: a constant of another shape")
        return self  # constants do not enter G

    __radd__ = __add__

    def __neg__(self):
        return self * -1.0

    def __sub__(self, other):
        return self + (-other if isinstance(other, Lin) else other)

    def __rsub__(self, other):
        return (-self) + other

    def __mul__(self, s):
        if isinstance(s, Lin) or np.ndim(s) != 0:
            raise TypeError("Lin: only scalar multiples are linear here")
        s = float(s)
        return self._new(self.shape, [(n, s * L, R, f) for n, L, R, f in self.terms])

    __rmul__ = __mul__

    def __truediv__(self, s):
        return self * (1.0 / float(s))

    def __matmul__(self, B):
        if isinstance(B, Lin):
            raise TypeError("Lin: a product of two unknowns is not linear")
        B = np.asarray(B, float)
        return self._new((self.shape[0], B.shape[1]), [(n, L, B.T @ R, f) for n, L, R, f in self.terms])

    def __rmatmul__(self, A):
        A = np.asarray(A, float)
        return self._new((A.shape[0], self.shape[1]), [(n, A @ L, R, f) for n, L, R, f in self.terms])

    @property
    def T(self):
        return self._new(self.shape[::-1], [(n, R, L, f if self.symmetric[n] else not f) for n, L, R, f in self.terms])

    def __getitem__(self, key):
        key = key if isinstance(key, tuple) else (key,)
        key = tuple(k for k in key if k is not Ellipsis)
        if len(key) == 1:
            key = key + (slice(None),)
        if len(key) != 2:
            raise TypeError("Lin: only 2-D indexing")
        rows, cols = np.arange(self.shape[0])[key[0]], np.arange(self.shape[1])[key[1]]
        if np.ndim(rows) != 1 or np.ndim(cols) != 1:
            raise TypeError("Lin: only slices and index lists")
        return self._new((len(rows), len(cols)), [(n, L[rows], R[cols], f) for n, L, R, f in self.terms])


def _bmat(rows):
    """Block assembly for :class:`Lin` entries (constant entries only give their shapes)."""
    hs = [np.shape(row[0])[0] for row in rows]
    ws = [np.shape(b)[1] for b in rows[0]]
    H, Wd = sum(hs), sum(ws)
    terms, sym = [], {}
    r0 = 0
    for row, h in zip(rows, hs):
        c0 = 0
        for blk, w in zip(row, ws):
            if isinstance(blk, Lin):
                sym.update(blk.symmetric)
                for n, L, R, f in blk.terms:
                    Lp = np.zeros((H, L.shape[1]))
                    Lp[r0:r0 + h] = L
                    Rp = np.zeros((Wd, R.shape[1]))
                    Rp[c0:c0 + w] = R
                    terms.append((n, Lp, Rp, f))
            c0 += w
        r0 += h
    return Lin((H, Wd), terms, sym)


def trace_ops():
    """The :class:`~jaxdelay.lmi.conditions._ops.Ops` that assemble :class:`Lin` blocks.

    Returns
    -------
    Ops
    """
    from .conditions._ops import Ops

    return Ops(_bmat, lambda r, c: np.zeros((r, c)), lambda k: np.eye(k), lambda h: 1.0 / (h * h))


def _compress(pairs, tol=1e-13):
    """Σ_t L_t X R_tᵀ with the fewest terms (the rank of Σ_t vec(L_t) vec(R_t)ᵀ): (Lc, Rc), term t in columns
    t·r … (t+1)·r of Lc (and t·c … of Rc)."""
    k, r = pairs[0][0].shape
    c = pairs[0][1].shape[1]
    VL = np.stack([L.reshape(-1) for L, _ in pairs], 1)
    VR = np.stack([R.reshape(-1) for _, R in pairs], 1)
    QL, RL = np.linalg.qr(VL)
    QR, RR = np.linalg.qr(VR)
    U, s, Vt = np.linalg.svd(RL @ RR.T)
    keep = s > tol * max(s[0], 1e-300) if s.size and s[0] > 0 else np.zeros(0, bool)
    if not keep.any():
        return None
    Lk = (QL @ (U[:, keep] * s[keep])).T.reshape(-1, k, r)
    Rk = (QR @ Vt[keep].T).T.reshape(-1, k, c)
    return np.concatenate(list(Lk), 1), np.concatenate(list(Rk), 1)


def block_factors(sign, lin: Lin):
    """{unknown: (Lc, Rc)} of one PSD block of the conic data, sign·sym(M) − εI ⪰ 0 with M = ``lin``: G's
    column map of that block is X ↦ −sign·sym(Σ_t L_t X R_tᵀ) (G x + s = h). A transposed term L Xᵀ Rᵀ counts
    as R X Lᵀ (the same symmetric part)."""
    by = {}
    for n, L, R, f in lin.terms:
        if f and not lin.symmetric[n]:
            L, R = R, L
        by.setdefault(n, []).append((-sign * L, R))
    out = {}
    for n, pairs in by.items():
        comp = _compress(pairs)
        if comp is not None:
            out[n] = comp
    return out


def trace_blocks(blocks, variables):
    """The factors of every PSD block a builder makes, or None when the builder does not trace.

    Parameters
    ----------
    blocks : callable
        ``blocks(lk, gamma2, ops)`` → [(sign, matrix)], as :class:`~jaxdelay.lmi._conic.FixedGainData` calls it.
    variables : list of (str, (int, int), bool)
        (name, shape, symmetric) of the LK matrices.

    Returns
    -------
    list of dict or None
        Per block, {unknown: (Lc, Rc)} (:func:`block_factors`).
    """
    lk = {name: Lin.unknown(name, shp, sym) for name, shp, sym in variables}
    try:
        out = blocks(lk, 0.0, trace_ops())
    except (TypeError, ValueError, IndexError, AttributeError):
        return None
    res = []
    for sign, M in out:
        if not isinstance(M, Lin):
            return None
        res.append(block_factors(sign, M))
    return res


def svec_rows(blocks, variables, size, eps):
    """Each block's conic rows (A, b, order) with b − A x = svec(sign·M(x) − εI), as
    :func:`~jaxdelay.lmi._conic.psd_rows` makes them from the stack of unit points, but straight from the traced
    factors: the svec entry (p, q) of the coordinate E_ij is ½ Σ_t L_t[p, i] R_t[q, j] + L_t[q, i] R_t[p, j], one
    small product per row and LK matrix, with no stack of unit points (Wirtinger at n = 16: 1826 matrices of order
    98 per block) to build, symmetrise and gather. None when the builder does not trace.

    Parameters
    ----------
    blocks : callable
        ``blocks(lk, gamma2, ops)`` → [(sign, matrix)].
    variables : list of (str, (int, int), bool)
        (name, shape, symmetric) of the LK matrices, in coordinate order; γ² is the last coordinate.
    size : int
        The number of coordinates (the LK matrices' and γ²).
    eps : float
        The margin ε.

    Returns
    -------
    list of (ndarray, ndarray, int) or None
    """
    from .conditions._ops import Ops

    numpy_ops = Ops(np.block, lambda r, c: np.zeros((r, c)), lambda k: np.eye(k), lambda h: 1.0 / (h * h))
    lk = {name: Lin.unknown(name, shp, sym) for name, shp, sym in variables}
    try:
        traced = blocks(lk, 0.0, trace_ops())
        zero = {name: np.zeros(shp) for name, shp, _ in variables}
        at0, at1 = blocks(zero, 0.0, numpy_ops), blocks(zero, 1.0, numpy_ops)
    except (TypeError, ValueError, IndexError, AttributeError):
        return None
    if not (len(traced) == len(at0) == len(at1)) or not all(isinstance(M, Lin) for _, M in traced):
        return None
    vs, o = [], 0
    for name, shp, sym in variables:
        vs.append(_Var(name, shp, sym, o))
        o += vs[-1].size
    if o + 1 != size:
        return None
    out = []
    for (sign, M), (_, M0), (_, M1) in zip(traced, at0, at1):
        M0, M1 = np.asarray(M0, float), np.asarray(M1, float)
        k = M0.shape[-1]
        if M.shape != (k, k) or M0.shape != (k, k):
            return None
        p, q, sk = svec_pairs(k)
        cols = np.zeros((len(p), size))
        fac = block_factors(-1.0, M)         # −sign·(−1) = +1: the builder's own matrix, no sign
        for v in vs:
            if v.name not in fac:
                continue
            Lc, Rc = fac[v.name]
            T = Lc.shape[1] // v.r
            Lp, Lq = Lc[p].reshape(-1, T, v.r), Lc[q].reshape(-1, T, v.r)
            Rp, Rq = Rc[p].reshape(-1, T, v.c), Rc[q].reshape(-1, T, v.c)
            X = 0.5 * (Lp.transpose(0, 2, 1) @ Rq + Lq.transpose(0, 2, 1) @ Rp)      # [(p, q), i, j]
            for i, j, w in v.variants:
                cols[:, v.sl] += w * X[:, i, j]
        S0, S1 = 0.5 * (M0 + M0.T), 0.5 * (M1 + M1.T)
        base = S0[p, q] * sk
        cols[:, -1] = (S1 - S0)[p, q]
        cols *= sk[:, None]
        # sparse at once: the dense columns of every block at a time would be the data build's peak (n = 32 under
        # wirtinger: 7233 unknowns by 87 000 rows, 5 GiB, and its concatenation as much again)
        out.append((sp.csr_matrix(-sign * cols), sign * base - eps * np.where(p == q, 1.0, 0.0), k))
    return out


class Structure:
    """What :class:`StructuredKKT` needs beyond the conic data: the LK matrices' coordinates and every PSD block's
    factors, in the order of the data's PSD cones.

    Parameters
    ----------
    variables : list of (str, (int, int), bool, int)
        (name, shape, symmetric, offset of its first coordinate): symmetric ones in the upper triangle column by
        column (E_ii, E_ij + E_ji), others column-major (E_ij).
    blocks : list of dict
        Per PSD cone, {name: (Lc, Rc)} (:func:`block_factors`).
    """

    def __init__(self, variables, blocks):
        self.variables, self.blocks = variables, blocks


def _sym_pairs(k):
    return [(i, j) for j in range(k) for i in range(j + 1)]


def svec_pairs(k):
    """(p, q, scale) of Clarabel's svec of order k: the entries (p, q), p ≤ q, of the upper triangle column by column,
    and their scale (1 on the diagonal, √2 off it), so that svec(X)ᵀ svec(Y) = trace(XY)."""
    pairs = _sym_pairs(k)
    p = np.array([i for i, _ in pairs])
    q = np.array([j for _, j in pairs])
    return p, q, np.where(p == q, 1.0, math.sqrt(2.0))


class _Var:
    """One LK matrix's coordinates: vec(X) = T x (column-major vec), T a 0/1 matrix given by two index lists."""

    def __init__(self, name, shape, symmetric, offset):
        self.name, (self.r, self.c), self.sym, self.offset = name, shape, symmetric, offset
        if symmetric:
            pairs = _sym_pairs(self.r)
            self.p1 = np.array([i + j * self.r for i, j in pairs])
            self.p2 = np.array([j + i * self.r for i, j in pairs])
            self.off = np.array([i != j for i, j in pairs])
        else:
            self.p1 = np.arange(self.r * self.c)
            self.p2, self.off = self.p1, np.zeros(self.r * self.c, bool)
        self.size = len(self.p1)
        self.sl = slice(offset, offset + self.size)
        # coordinate e is Σ w·E_ij over these (i, j, w): E_ij (+ E_ji for a symmetric matrix's off-diagonal entry)
        i1, j1 = self.p1 % self.r, self.p1 // self.r
        self.variants = [(i1, j1, np.ones(self.size))]
        if symmetric:
            self.variants.append((j1, i1, self.off.astype(float)))

    def mat(self, x):
        """X (r × c) of its coordinates."""
        v = np.zeros(self.r * self.c)
        v[self.p1] = x
        v[self.p2[self.off]] = x[self.off]
        return v.reshape(self.c, self.r).T

    def coords(self, G):
        """Tᵀ vec(G): the coordinates' share of ⟨G, X⟩."""
        v = G.T.reshape(-1)
        return v[self.p1] + np.where(self.off, v[self.p2], 0.0)

    def rows(self, M):
        """Tᵀ M (rows of a matrix indexed by vec(X))."""
        return M[self.p1] + self.off[:, None] * M[self.p2]


def _unsvec(v, k):
    """The symmetric matrix of Clarabel's svec (upper triangle column by column, off-diagonal × √2)."""
    ii, jj, sk = svec_pairs(k)
    scale = 1.0 / sk
    M = np.zeros((k, k))
    M[ii, jj] = v * scale
    M[jj, ii] = v * scale
    return M


class StructuredKKT:
    """CVXOPT's G as an operator and a KKT solver (normal equations, Cholesky) built from a :class:`Structure`.

    Parameters
    ----------
    data : ConicData
        The SDP (nonnegative and PSD cones only).
    structure : Structure
        Its LK matrices' factors; every coordinate not in ``structure.variables`` is a dense column.

    Raises
    ------
    ValueError
        When the data has second-order cones or the structure does not match the data's PSD cones.
    """

    def __init__(self, data, structure: Structure):
        import scipy.sparse as sp

        self.p = data.A.shape[1]
        self.vars = [_Var(*v) for v in structure.variables]
        covered = np.zeros(self.p, bool)
        for v in self.vars:
            covered[v.sl] = True
        self.dense = np.flatnonzero(~covered)
        A = sp.csr_matrix(data.A)
        nonneg, psd, r = [], [], 0
        for kind, k in data.cones:
            size = k * (k + 1) // 2 if kind == "psd" else k
            if kind == "nonneg":
                nonneg.append(np.arange(r, r + size))
            elif kind == "psd":
                psd.append((np.arange(r, r + size), k))
            else:
                raise ValueError("StructuredKKT: only nonnegative and PSD cones")
            r += size
        if len(psd) != len(structure.blocks):
            raise ValueError("StructuredKKT: the structure's blocks are not the data's PSD cones")
        nonneg = np.concatenate(nonneg) if nonneg else np.zeros(0, int)
        self.ml = len(nonneg)
        self.Gl = A[nonneg].toarray() if self.ml else np.zeros((0, self.p))
        self.hl = data.b[nonneg]
        self.ks = [k for _, k in psd]
        self.blocks = []
        hs = [self.hl]
        Ad = A[:, self.dense].toarray() if len(self.dense) else None
        for (rows, k), fac in zip(psd, structure.blocks):
            C = [_unsvec(Ad[rows, j], k) for j in range(len(self.dense))] if Ad is not None else []
            terms = []
            for v in self.vars:
                if v.name in fac:
                    Lc, Rc = fac[v.name]
                    terms.append((v, Lc, Rc, Lc.shape[1] // v.r))
            self.blocks.append((k, terms, C))
            hs.append(np.tril(_unsvec(data.b[rows], k)).T.reshape(-1))
        self.h = np.concatenate(hs)
        self.dims = {"l": self.ml, "q": [], "s": self.ks}
        self.offsets = np.cumsum([self.ml] + [k * k for k in self.ks])
        self.assembly_s = 0.0

    # -- G as an operator -------------------------------------------------------------------------
    def block_matrices(self, x, blocks=None):
        """The symmetric matrices of G x in each PSD block (``blocks``: other factors of the same layout, e.g. the
        scaled ones of :meth:`kktsolver`)."""
        mats = {v.name: v.mat(x[v.sl]) for v in self.vars}
        out = []
        for k, terms, C in (self.blocks if blocks is None else blocks):
            Y = np.zeros((k, k))
            for v, Lc, Rc, T in terms:
                LX = np.einsum("mti,ij->mtj", Lc.reshape(k, T, v.r), mats[v.name]).reshape(k, T * v.c)
                Y += LX @ Rc.T
            Y = 0.5 * (Y + Y.T)
            for j, Cd in zip(self.dense, C):
                Y += x[j] * Cd
            out.append(Y)
        return out

    def matvec(self, x, blocks=None, Gl=None):
        """G x in CVXOPT's layout (nonnegative rows, then each PSD block k × k column-major, lower triangle)."""
        parts = [(self.Gl if Gl is None else Gl) @ x]
        parts += [np.tril(Y).T.reshape(-1) for Y in self.block_matrices(x, blocks)]
        return np.concatenate(parts)

    def rmatvec(self, z, blocks=None, Gl=None):
        """Gᵀ z, z in CVXOPT's layout (each PSD block read from its lower triangle)."""
        out = (self.Gl if Gl is None else Gl).T @ z[:self.ml]
        for (k, terms, C), o in zip(self.blocks if blocks is None else blocks, self.offsets):
            S = z[o:o + k * k].reshape(k, k).T
            Y = np.tril(S) + np.tril(S, -1).T
            for v, Lc, Rc, T in terms:
                out[v.sl] += v.coords(self._grad(Y, Lc, Rc, T, v))
            for j, Cd in zip(self.dense, C):
                out[j] += np.sum(Y * Cd)
        return out

    @staticmethod
    def _grad(Y, Lc, Rc, T, v):
        """Σ_t L_tᵀ Y R_t (r × c): ⟨Y, sym(Σ_t L_t E_ij R_tᵀ)⟩ is its (i, j) entry."""
        k = Lc.shape[0]
        Ls = Lc.reshape(k, T, v.r).transpose(1, 0, 2).reshape(T * k, v.r)
        YR = (Y @ Rc).reshape(k, T, v.c).transpose(1, 0, 2).reshape(T * k, v.c)
        return Ls.T @ YR

    def G(self, x, y, alpha=1.0, beta=0.0, trans="N"):
        """CVXOPT's operator form of G: y := α G x + β y (``trans="T"``: α Gᵀ x + β y)."""
        xv = np.array(x, float).reshape(-1)
        yv = np.array(y, float).reshape(-1)
        r = self.matvec(xv) if trans == "N" else self.rmatvec(xv)
        yv = alpha * r + (beta * yv if beta else 0.0)
        y[:] = _cvx_matrix(yv)

    # -- the normal equations -----------------------------------------------------------------------
    def hessian(self, Rs, d2):
        """H = Gᵀ W⁻¹ W⁻ᵀ G from each PSD block's scaling factor R (W⁻ᵀ: X ↦ Rᵀ X R, CVXOPT's W['rti']) and the
        nonnegative rows' weights d2 (1/d² of CVXOPT's W['d']). The factors are scaled first (Rᵀ L_t), as CVXOPT
        scales G's columns: the Grams of the scaled factors keep H's rounding that of a Gram matrix, where
        Z = R Rᵀ would square the scaling's condition number (10¹⁶ near the optimum)."""
        H = (self.Gl.T * d2) @ self.Gl
        grams = {}
        nd = len(self.dense)
        self.scaled = []
        for (k, terms, C), R in zip(self.blocks, Rs):
            SL = [R.T @ Lc for _, Lc, _, _ in terms]
            SR = [R.T @ Rc for _, _, Rc, _ in terms]
            Cs = [R.T @ Cd @ R for Cd in C]
            self.scaled.append((k, [(v, a, b, T) for (v, _, _, T), a, b in zip(terms, SL, SR)], Cs))
            for a, (va, _, _, Ta) in enumerate(terms):
                for b in range(a, len(terms)):
                    vb, _, _, Tb = terms[b]
                    g = grams.setdefault((va.name, vb.name), ([], [], [], []))
                    ra, ca, rb, cb = va.r, va.c, vb.r, vb.c
                    # s = (t, u): A_s[j, k] = (R_tᵀ Z L'_u)_jk, B_s[l, i] = (R'_uᵀ Z L_t)_li,
                    # C_s[j, l] = (R_tᵀ Z R'_u)_jl, D_s[k, i] = (L'_uᵀ Z L_t)_ki (Z = R Rᵀ folded into the scaled factors)
                    g[0].append((SR[a].T @ SL[b]).reshape(Ta, ca, Tb, rb).transpose(0, 2, 1, 3).reshape(-1, ca, rb))
                    g[1].append((SR[b].T @ SL[a]).reshape(Tb, cb, Ta, ra).transpose(2, 0, 1, 3).reshape(-1, cb, ra))
                    g[2].append((SR[a].T @ SR[b]).reshape(Ta, ca, Tb, cb).transpose(0, 2, 1, 3).reshape(-1, ca, cb))
                    g[3].append((SL[b].T @ SL[a]).reshape(Tb, rb, Ta, ra).transpose(2, 0, 1, 3).reshape(-1, rb, ra))
            for i, Cd in enumerate(Cs):
                jd = self.dense[i]
                for i2 in range(i, nd):
                    val = np.sum(Cd * Cs[i2])
                    H[jd, self.dense[i2]] += val
                    if i2 != i:
                        H[self.dense[i2], jd] += val
                for (v, _, _, T), Ls, Rsc in zip(terms, SL, SR):
                    gv = v.coords(self._grad(Cd, Ls, Rsc, T, v))
                    H[jd, v.sl] += gv
                    H[v.sl, jd] += gv
        byname = {v.name: v for v in self.vars}
        for (na, nb), g in grams.items():
            va, vb = byname[na], byname[nb]
            Hb = self._pair(va, vb, *(np.concatenate(x) for x in g))
            H[va.sl, vb.sl] += Hb
            if na != nb:
                H[vb.sl, va.sl] += Hb.T
        return H

    @staticmethod
    def _pair(va, vb, A, B, C, D):
        """The block of H between the coordinates of va and vb, summed over every block and pair of terms s:
        ½ Σ_s A_s[j, k] B_s[l, i] + C_s[j, l] D_s[k, i] at the unit matrices E_ij of va and E_kl of vb (module
        docstring), as two matrix products over s, read off at each coordinate's (i, j) (and (j, i))."""
        S, ca, rb = A.shape
        cb, ra = B.shape[1:]
        P1 = (A.transpose(1, 2, 0).reshape(ca * rb, S) @ B.reshape(S, cb * ra)).reshape(ca, rb, cb, ra)  # [j, k, l, i]
        P2 = (C.transpose(1, 2, 0).reshape(ca * cb, S) @ D.reshape(S, rb * ra)).reshape(ca, cb, rb, ra)  # [j, l, k, i]
        out = np.zeros((va.size, vb.size))
        for i, j, w in va.variants:
            for k, l, w2 in vb.variants:
                ww = w[:, None] * w2[None, :]
                J, I, K, L = j[:, None], i[:, None], k[None, :], l[None, :]
                out += ww * (P1[J, K, L, I] + P2[J, L, K, I])
        return 0.5 * out

    def kktsolver(self, W):
        """``conelp``'s kktsolver: factor H at the scaling W, return the solver of the KKT system."""
        from cvxopt import lapack, matrix, misc

        t0 = time.perf_counter()
        Rs = [np.array(rti, float) for rti in W["rti"]]
        d2 = np.array(W["di"], float).reshape(-1) ** 2 if self.ml else np.zeros(0)
        Hm = matrix(self.hessian(Rs, d2))
        # CVXOPT's LAPACK (the factor of its own chol solver): SciPy's OpenBLAS potrf took 0.35 s at order 465
        # on this 2-core machine where this one takes 10 ms; a singular H raises ArithmeticError as CVXOPT's does
        lapack.potrf(Hm)
        self.assembly_s += time.perf_counter() - t0

        blocks, Gl = self.scaled, self.Gl * np.sqrt(d2)[:, None]

        def solve(x, y, z):
            # as CVXOPT's chol: with Gs = W⁻ᵀG and bzs = W⁻ᵀ bz, H ux = bx + Gsᵀ bzs, and z := Gs ux − bzs (= W uz)
            bzs = matrix(z)
            misc.scale(bzs, W, trans="T", inverse="I")
            bv = np.array(bzs, float).reshape(-1)
            u = matrix(np.array(x, float).reshape(-1) + self.rmatvec(bv, blocks, Gl))
            lapack.potrs(Hm, u)
            x[:] = u
            z[:] = matrix(self.matvec(np.array(u, float).reshape(-1), blocks, Gl) - bv)

        return solve


@functools.lru_cache(maxsize=1)
def _controller():
    try:
        from threadpoolctl import ThreadpoolController
    except ImportError:  # pragma: no cover - a dependency; without it NumPy's BLAS keeps its threads
        return None
    return ThreadpoolController()


def one_blas_thread():
    """A context in which NumPy's BLAS runs on one thread, as CVXOPT's own BLAS does. The products here are small
    (order ~100 by a few hundred) and many: on the 2-core machine under load 6, NumPy's two OpenBLAS threads made
    one normal-matrix assembly at n = 16 (Wirtinger) take 1.1–1.5 s against 0.23–0.33 s on one thread (the
    scaled factors' products alone 30 ms a block against 0.1 ms).

    Returns
    -------
    context manager
    """
    c = _controller()
    return contextlib.nullcontext() if c is None else c.limit(limits=1, user_api="blas")


def _cvx_matrix(v):
    from cvxopt import matrix

    return matrix(np.ascontiguousarray(v, float))
