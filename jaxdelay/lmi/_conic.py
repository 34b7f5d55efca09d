"""Affine LMIs written straight into Clarabel's conic data, without a modelling layer.

A condition's matrices are affine in its unknowns (the LK matrices and γ² for a fixed gain; the
step's point for the descent), and every builder is written once with ``@``, ``+``, ``*`` and
transposes (:mod:`jaxdelay.lmi.conditions`). Evaluated on a *stack* of points, the zero point and
one unit point per coordinate (:class:`Stack`, :data:`STACKED`), one call gives each matrix as
vec(M) = G x + g. That is the whole of cvxpy's canonicalisation for these problems, at a fraction of
its cost: a fixed-gain analysis re-solved through cvxpy spends ~4 ms in ``get_problem_data`` and its
unpacking (the DPP re-application), for ~2.5 ms of Clarabel (Example 2).

:class:`FixedGainData` is the fixed-gain SDP of any condition (:class:`~jaxdelay.lmi._builders.AnalysisProblem`
uses it first, cvxpy only when Clarabel fails on it); the descent's step (``synthesis._steps``) builds
its data from the same pieces.
"""
from __future__ import annotations

import math

import numpy as np
import scipy.sparse as sp

from .conditions import Condition
from .conditions._ops import Ops


class Stack(np.ndarray):
    """A stack of matrices (k × r × c) whose ``.T`` transposes each matrix: lets the one LMI builder
    (written with ``@``, ``+``, ``*`` and ``.T``) evaluate k points in one NumPy call."""

    @property
    def T(self):
        return np.swapaxes(self, -1, -2)


def stack(arr) -> Stack:
    return np.asarray(arr, float).view(Stack)


def stacked_bmat(rows):
    """np.block for rows of 2-D blocks and stacks of blocks (broadcast to the stack), written into one
    preallocated array (np.block's checks cost more than the arithmetic at these sizes)."""
    lead = max((np.shape(b)[:-2] for row in rows for b in row), key=len)
    hs = [np.shape(row[0])[-2] for row in rows]
    ws = [np.shape(b)[-1] for b in rows[0]]
    out = np.empty(lead + (sum(hs), sum(ws)))
    r0 = 0
    for row, h in zip(rows, hs):
        c0 = 0
        for blk, w in zip(row, ws):
            out[..., r0:r0 + h, c0:c0 + w] = blk
            c0 += w
        r0 += h
    return out


STACKED = Ops(stacked_bmat, lambda r, c: np.zeros((r, c)), lambda k: np.eye(k), lambda h: 1.0 / (h * h))


def sym_basis(n):
    """The symmetric basis, E_ii and E_ij + E_ji (i < j), as a stack, in the order of the upper
    triangle column by column (Clarabel's svec order)."""
    idx = [(i, j) for j in range(n) for i in range(j + 1)]
    E = np.zeros((len(idx), n, n))
    for k, (i, j) in enumerate(idx):
        E[k, i, j] = E[k, j, i] = 1.0
    return E


def full_basis(r, c):
    """The basis E_ij of r × c matrices, column-major (vec order)."""
    E = np.zeros((r * c, r, c))
    for k in range(r * c):
        E[k, k % r, k // r] = 1.0
    return E


def svec(k):
    """(rows of vec(M) that svec keeps, their scale): the upper triangle column by column, off-diagonal
    entries times √2, so that svec(X)'svec(Y) = trace(XY)."""
    idx = [(i, j) for j in range(k) for i in range(j + 1)]
    return np.array([i + j * k for i, j in idx]), np.array([1.0 if i == j else math.sqrt(2.0) for i, j in idx])


def psd_rows(M, sign: float, eps: float):
    """Clarabel rows of ``sign``·M − εI ⪰ 0 for a stack M = [M(0); M(e_1); …; M(e_K)] of one affine
    matrix at the zero point and the unit points (symmetrised: (M + M')/2, as cvxpy's ``lmi_le``):
    (A dense, b, order) with s = b − A x = svec(sign·M(x) − εI)."""
    M = np.asarray(M)
    M = 0.5 * (M + np.swapaxes(M, -1, -2))
    k = M.shape[-1]
    rk, sk = svec(k)
    flat = M.transpose(0, 2, 1).reshape(M.shape[0], -1)[:, rk] * sk      # svec of each point
    base, cols = flat[0], flat[1:] - flat[0]
    A = -sign * cols.T
    b = sign * base - eps * np.eye(k).reshape(-1, order="F")[rk] * sk
    return A, b, k


class FixedGainData:
    """The fixed-gain SDP of a condition, min γ² s.t. its positive blocks ⪰ εI and its negative blocks
    ⪯ −εI at every vertex (what :class:`~jaxdelay.lmi._builders.AnalysisProblem` states in cvxpy), as
    conic data. Coordinates x: each LK matrix in the order of ``condition.variables()`` (symmetric ones
    in :func:`sym_basis`, others in :func:`full_basis`), then γ².

    Each call evaluates the builder once per vertex on the stack of unit points, and checks the
    result against one unstacked evaluation (2-D matrices) at a random point: a builder that does not broadcast
    over stacks (it raises, or gives wrong data) makes :meth:`data` return None, then and for every
    later call, and the caller uses cvxpy.
    """

    def __init__(self, plant, condition: Condition, eps: float):
        self.plant, self.condition, self.eps = plant, condition, eps
        self.vars = [(v.name, v.shape(plant.n), v.symmetric) for v in condition.variables()]
        self.bases = [sym_basis(s[0]) if sym else full_basis(*s) for _, s, sym in self.vars]
        self.offsets = np.cumsum([0] + [len(E) for E in self.bases])
        self.size = int(self.offsets[-1]) + 1                              # … and γ² last
        pts = 1 + self.size
        self.lk = {}
        for (name, shp, _), E, o in zip(self.vars, self.bases, self.offsets):
            S = np.zeros((pts,) + shp)
            S[1 + o:1 + o + len(E)] = E
            self.lk[name] = stack(S)
        g2 = np.zeros((pts, 1, 1))
        g2[-1] = 1.0
        self.g2 = stack(g2)
        self._probe = np.random.default_rng(0).standard_normal(self.size)
        self.stackable = True   # False once a stacked evaluation failed or disagreed: cvxpy from then on

    def unpack(self, x):
        """(name → matrix, γ²) of the coordinates x."""
        mats = {name: np.tensordot(x[o:o + len(E)], E, 1) for (name, _, _), E, o in zip(self.vars, self.bases, self.offsets)}
        return mats, float(x[-1])

    def data(self, F, coef):
        """The SDP at gain F and the condition's coefficients ``coef`` (floats), or None when a
        builder's stacked evaluation does not match its plain one (or F or a coefficient is not finite)."""
        from ._solvers import ConicData
        cond, eps = self.condition, self.eps
        F = np.asarray(F, float)
        if not (np.all(np.isfinite(F)) and all(np.isfinite(float(c)) for c in coef.values())):
            return None  # the cvxpy statement reports what the solvers make of it
        if not self.stackable:
            return None
        try:
            blocks = [(1.0, M) for _, M in cond.positive(self.lk, STACKED)]
            for i in range(self.plant.n_vertices):
                v = self.plant.vertex(i)
                blocks += [(-1.0, M) for _, M in cond.negative(v, F, self.lk, coef, self.g2, ops=STACKED)]
        except (ValueError, IndexError, TypeError):  # a builder that does not broadcast over stacks
            self.stackable = False
            return None
        # the check: G x + g at a random x against the builder's own unstacked value there
        x = self._probe
        mats, g2 = self.unpack(x)
        ref = [M for _, M in cond.positive(mats, STACKED)]   # 2-D blocks: an unstacked evaluation
        for i in range(self.plant.n_vertices):
            ref += [M for _, M in cond.negative(self.plant.vertex(i), F, mats, coef, g2, ops=STACKED)]
        if len(ref) != len(blocks):
            self.stackable = False
            return None
        rows_A, b, cones = [], [], []
        for (sign, M), R in zip(blocks, ref):
            M = np.asarray(M)
            R = np.asarray(R, float)
            if M.ndim != 3 or M.shape[0] != 1 + self.size or M.shape[1:] != R.shape:
                self.stackable = False
                return None
            lin = M[0] + np.tensordot(x, M[1:] - M[0], 1)
            if not np.allclose(lin, R, rtol=1e-9, atol=1e-9 * (1.0 + np.abs(R).max())):
                self.stackable = False
                return None
            A, bb, k = psd_rows(M, sign, eps)
            rows_A.append(A)
            b.append(bb)
            cones.append(("psd", k))
        nonneg = np.zeros((1, self.size))
        nonneg[0, -1] = -1.0                                              # γ² ≥ 0
        rows_A.append(nonneg)
        b.append(np.zeros(1))
        cones.append(("nonneg", 1))
        c = np.zeros(self.size)
        c[-1] = 1.0
        return ConicData(c, sp.csc_matrix(np.concatenate(rows_A)), np.concatenate(b), cones)
