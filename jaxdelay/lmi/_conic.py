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


import numpy as np
import scipy.sparse as sp

from .. import _limits
from ..errors import InputError
from .conditions import Condition
from .conditions._ops import NUMPY, Ops
from . import _kkt
from ._solvers import ConicData, check_memory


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
    p, q, sk = _kkt.svec_pairs(k)
    return p + q * k, sk


def psd_rows(M, sign: float, eps: float, scaled: bool = False):
    """Clarabel rows of ``sign``·M − εI ⪰ 0 for a stack M = [M(0); M(e_1); …; M(e_K)] of one affine
    matrix at the zero point and the unit points (symmetrised: (M + M')/2, as cvxpy's ``lmi_le``):
    (A dense, b, order) with s = b − A x = svec(sign·M(x) − εI), or with ``scaled`` the congruent
    svec(D (sign·M(x) − εI) D), D = diag(:func:`congruence_scaling` (M))."""
    M = np.asarray(M)
    M = 0.5 * (M + np.swapaxes(M, -1, -2))
    k = M.shape[-1]
    rk, sk = svec(k)
    flat = M.transpose(0, 2, 1).reshape(M.shape[0], -1)[:, rk] * sk      # svec of each point
    base, cols = flat[0], flat[1:] - flat[0]
    A = -sign * cols.T
    b = sign * base - eps * np.eye(k).reshape(-1, order="F")[rk] * sk
    if not scaled:
        return A, b, k
    # the same cone in congruent rows, D (sign·M − εI) D ⪰ 0: the feasible set and the point x are unchanged, the
    # solver sees rows of one magnitude (Example 1's gain |F| = 4.4e4 puts the rows' largest entries 1 to 9.8e3 apart
    # in one block, and Clarabel, which can scale a PSD cone only as a whole, fails there or stops inaccurate)
    dk = congruence_scaling(M)
    w = np.outer(dk, dk).reshape(-1, order="F")[rk]
    return A * w[:, None], b * w, k


def congruence_scaling(M, sweeps: int = 3) -> np.ndarray:
    """The diagonal d of a congruence D = diag(d) that equilibrates the affine matrix M(x): symmetric Ruiz sweeps
    on C_ij = max over the stack of |M_ij| (the constant part and every coefficient), d_i ← d_i / √(max_j d_i C_ij d_j),
    so that every row of D C D has its largest entry near 1.

    Parameters
    ----------
    M : ndarray, shape (K, k, k)
        The stack of one affine matrix at the zero point and the unit points (as :func:`psd_rows` takes it).
    sweeps : int
        Ruiz sweeps (each one moves every row's largest entry towards 1).

    Returns
    -------
    ndarray, shape (k,)
        Positive scale factors (1 on a row that is zero everywhere).
    """
    C = np.abs(np.asarray(M)).max(axis=0)
    d = np.ones(C.shape[0])
    for _ in range(sweeps):
        r = (C * d[:, None] * d[None, :]).max(axis=1)
        d = d / np.sqrt(np.where(r > 0, r, 1.0))
    return d


BY_UNKNOWN_FROM = 100
"""Unknowns from which :class:`FixedGainData` evaluates its builder one LK matrix at a time
(:meth:`FixedGainData._by_unknown`). Measured per data build (the scale section's plant, zero gain): paper n = 2
1.1 → 1.8 ms, n = 4 1.5 → 2.1 ms (one builder call per matrix costs more than the small stack), n = 8 (109 unknowns)
9.5 → 9.1 ms, n = 12 95 → 74 ms, Wirtinger n = 4 (121) 20 → 20 ms, n = 8 352 → 237 ms, n = 16 38 → 11 s."""


FACTOR_ROWS_FROM = 400
"""Unknowns from which :class:`FixedGainData` writes its rows straight from the builder's traced factors
(:func:`jaxdelay.lmi._kkt.svec_rows`; measured per data build, load 5–8: Wirtinger n = 8 (465 unknowns) 1.1 → 0.43 s,
n = 16 (1825) 18.8 → see the report; paper n = 12 (235) 0.18 → 0.12 s). Below, the stacks as before: their rows equal
those to rounding (1e-15 relative), and Clarabel's optimum of the two-sided Wirtinger SDP at n = 4 (183 unknowns)
moved by 1.7e-5 relative under that rounding."""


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
        self._probe = np.random.default_rng(0).standard_normal(self.size)   # the check's point
        self._probe_mats, self._probe_g2 = self.unpack(self._probe)
        self._positive = {}     # the positive blocks' rows, plain and congruence-scaled (built on first use)
        self.stackable = True   # False once a stacked evaluation failed or disagreed: cvxpy from then on

    def unpack(self, x):
        """(name → matrix, γ²) of the coordinates x."""
        mats = {name: np.tensordot(x[o:o + len(E)], E, 1) for (name, _, _), E, o in zip(self.vars, self.bases, self.offsets)}
        return mats, float(x[-1])

    def data(self, F, coef, scaled: bool = False):
        """The SDP at gain F and the condition's coefficients ``coef`` (floats), or None when a
        builder's stacked evaluation does not match its unstacked one (or F or a coefficient is not
        finite). The positive blocks do not depend on F or ``coef``: their rows are built once. ``scaled``: each
        block's rows congruence-scaled (:func:`psd_rows`), the same SDP for a solver that failed on the plain rows."""
        cond, nv = self.condition, self.plant.n_vertices
        F = np.asarray(F, float)
        if not (np.all(np.isfinite(F)) and all(np.isfinite(float(c)) for c in coef.values())):
            return None  # the cvxpy statement reports what the solvers make of it
        if not self.stackable:
            return None
        if scaled not in self._positive:
            self._positive[scaled] = self._rows(lambda lk, g2, ops: [(1.0, M) for _, M in cond.positive(lk, ops)],
                                                scaled)
        positive = self._positive[scaled]
        negative = None if positive is None else self._rows(
            lambda lk, g2, ops: [(-1.0, M) for i in range(nv) for _, M in cond.negative(self.plant.vertex(i), F, lk, coef,
                                                                                         g2, ops=ops)], scaled)
        if negative is None:
            return None
        rows_A, b, cones = [], [], []
        for A, bb, k in positive + negative:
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
        A = sp.vstack([sp.csr_matrix(R) for R in rows_A], format="csc")   # block by block: no dense copy of A
        return ConicData(c, A, np.concatenate(b), cones,
                         None if scaled else (lambda: self.structure(F, coef)))

    def structure(self, F, coef):
        """The Kronecker factors of :meth:`data`'s PSD blocks (:func:`jaxdelay.lmi._kkt.trace_blocks`), or None."""
        cond, nv = self.condition, self.plant.n_vertices
        fac = _kkt.trace_blocks(lambda lk, g2, ops: [(1.0, M) for _, M in cond.positive(lk, ops)] + [
            (-1.0, M) for i in range(nv) for _, M in cond.negative(self.plant.vertex(i), F, lk, coef, g2, ops=ops)],
            [(name, shp, sym) for name, shp, sym in self.vars])
        return None if fac is None else _kkt.Structure([v + (int(o),) for v, o in zip(self.vars, self.offsets)], fac)

    def _rows(self, blocks, scaled: bool = False):
        """[(A, b, order)] of ``blocks(lk, γ², ops)`` = [(sign, matrix)] on the stack of unit points, each
        checked against the unstacked evaluation at the random point ``_probe``; None (and
        :attr:`stackable` False from then on) when the builder raises on stacks or the two disagree."""
        if self.size >= FACTOR_ROWS_FROM and not scaled:
            # the rows from the builder's traced factors (no stack of unit points), checked at the probe as the stacks
            # are; one LK matrix at a time where the builder does not trace or the rows disagree
            out = self._checked_rows(blocks)
            if out is not None:
                return out
        out = self._checked(blocks, scaled, lambda: self._by_unknown(blocks) if self.size >= BY_UNKNOWN_FROM
                            else blocks(self.lk, self.g2, STACKED))
        if out is None:
            self.stackable = False
        return out

    def _checked_rows(self, blocks):
        """:func:`jaxdelay.lmi._kkt.svec_rows` of ``blocks``, or None when it gives None or its rows do not give the
        unstacked evaluation at the probe (b − A x = svec(sign·M(x) − εI), to 1e-9 relative)."""
        out = _kkt.svec_rows(blocks, self.vars, self.size, self.eps)
        ref = None if out is None else blocks(self._probe_mats, self._probe_g2, STACKED)
        if out is None or len(out) != len(ref):
            return None
        for (A, b, k), (sign, R) in zip(out, ref):
            R = np.asarray(R, float)
            if R.shape != (k, k):
                return None
            rk, sk = svec(k)
            S = 0.5 * (R + R.T)
            want = sign * S.T.reshape(-1)[rk] * sk - self.eps * np.eye(k).reshape(-1, order="F")[rk] * sk
            got = b - A @ self._probe
            if not np.allclose(got, want, rtol=1e-9, atol=1e-9 * (1.0 + np.abs(R).max())):
                return None
        return out

    def _checked(self, blocks, scaled, make):
        """:meth:`_rows` of the stacks ``make()`` gives, or None when it raises, gives None or disagrees with the
        unstacked evaluation at the probe."""
        try:
            stacked = make()
        except (ValueError, IndexError, TypeError):  # a builder that does not broadcast over stacks
            stacked = None
        ref = None if stacked is None else blocks(self._probe_mats, self._probe_g2, STACKED)  # 2-D: unstacked
        if stacked is None or len(stacked) != len(ref):
            return None
        out = []
        for (sign, M), (_, R) in zip(stacked, ref):
            M, R = np.asarray(M), np.asarray(R, float)
            if not self._agrees(M, R):
                return None
            out.append(psd_rows(M, sign, self.eps, scaled))
        return out

    def _by_unknown(self, blocks):
        """``blocks(self.lk, self.g2, STACKED)``, the same values, evaluated one LK matrix at a time: that matrix on
        the stack of its own unit points, every other one a 2-D zero (then γ² on its two points). A term of another
        matrix is then one 2-D product, not one per unit point of every matrix (the builders' selector products,
        E'XE, are most of the data's cost: Wirtinger, n = 12, 1033 unknowns). Each matrix's points are the rows of
        the full stack where the other matrices are zero, so every value is the full stack's."""
        zero = {name: np.zeros(shp) for name, shp, _ in self.vars}
        parts = []
        for (name, shp, _), E in zip(self.vars, self.bases):
            S = np.zeros((1 + len(E),) + shp)
            S[1:] = E
            parts.append(blocks(dict(zero, **{name: stack(S)}), 0.0, STACKED))
        g2 = np.zeros((2, 1, 1))
        g2[1] = 1.0
        parts.append(blocks(zero, stack(g2), STACKED))
        widths = [len(E) for E in self.bases] + [1]
        out = []
        for b, (sign, M0) in enumerate(parts[0]):
            M0 = np.asarray(M0)
            k = M0.shape[-1]
            full = np.empty((1 + self.size, k, k))
            full[0] = M0[0] if M0.ndim == 3 else M0
            row = 1
            for part, w in zip(parts, widths):
                if len(part) != len(parts[0]):
                    raise ValueError("the blocks differ between evaluations")
                M = np.asarray(part[b][1])
                # a matrix that does not enter the block leaves it 2-D: its unit points give the constant part
                full[row:row + w] = M[1:] if M.ndim == 3 else M
                row += w
            out.append((sign, full))
        return out

    def _agrees(self, M, R) -> bool:
        """Whether the stack M (zero point, then unit points) is affine data that gives the unstacked
        value R at the probe: G x + g = builder(x), to 1e-9 relative."""
        if M.ndim != 3 or M.shape[0] != 1 + self.size or M.shape[1:] != R.shape:
            return False
        lin = M[0] + np.tensordot(self._probe, M[1:] - M[0], 1)
        return bool(np.allclose(lin, R, rtol=1e-9, atol=1e-9 * (1.0 + np.abs(R).max())))


def data_size(plant, condition: Condition, h_max: float, d: float | None) -> tuple[int, list[int]]:
    """(unknowns, orders of the negative blocks over all vertices) of ``condition``'s fixed-gain SDP on
    ``plant``, from one evaluation at a random point (no stack): what :class:`FixedGainData` will hold is
    ``unknowns + 2`` matrices of each of these orders (the zero point, one unit point per unknown and
    γ²), 8 bytes an entry."""

    rng = np.random.default_rng(0)
    lk, size = {}, 1
    for v in condition.variables():
        r, c = v.shape(plant.n)
        M = rng.standard_normal((r, c))
        lk[v.name] = M + M.T if v.symmetric else M
        size += r * (r + 1) // 2 if v.symmetric else r * c
    coef = condition.coefficients(h_max, d, NUMPY)
    F = np.zeros((plant.m, plant.p))
    orders = [int(np.shape(M)[0]) for i in range(plant.n_vertices)
              for _, M in condition.negative(plant.vertex(i), F, lk, coef, 1.0, ops=NUMPY)]
    return size, orders


def check_sdp_size(plant, condition, h_max, d, source=None, field="condition") -> None:
    """Refuse, before anything is allocated, a fixed-gain SDP whose data cannot fit in memory.

    The conic data of :class:`FixedGainData` hold one matrix per unknown for every
    negative block (:func:`data_size`): a lower bound on the memory the SDP needs.
    ``bessel-legendre-99`` on a 2-state plant needs over 200 GiB by that count (it ended in a MemoryError
    at 30 GiB after minutes). Refused when the bound exceeds this machine's memory.
    """
    if condition.family == "paper":  # the smallest structure: its size grows with n only (free-matrix's as 36n²)
        return
    # the block orders do not depend on the delay bound's value (None: a search for the largest one)
    size, orders = data_size(plant, condition, 1.0 if h_max is None else h_max, d)
    need = (size + 1) * sum(k * k for k in orders) * 8
    have = _limits.physical_memory()
    if have is not None and need > have:
        raise InputError(f"{condition.name} on this plant is an SDP of {size} unknowns and {len(orders)} blocks of order "
                         f"{max(orders)}: its data need at least {need / 2**30:.3g} GiB, this machine has "
                         f"{have / 2**30:.3g} GiB; use a {'lower order' if condition.level() is not None else 'smaller condition'}",
                         source, field)


def sdp_shape(plant, condition: Condition, h_max: float, d: float | None, *, extra_unknowns: int = 0,
              extra_order: int = 0) -> tuple[int, list]:
    """(unknowns, cones) of ``condition``'s fixed-gain SDP on ``plant`` as :class:`FixedGainData` states it, from one
    evaluation at a random point (nothing of the SDP's size is allocated). ``extra_unknowns`` and ``extra_order``
    grow it into a design step's SDP (the gain's entries; the rows the step's Schur complement adds to each
    negative block)."""
    size, orders = data_size(plant, condition, 1.0 if h_max is None else h_max, d)
    rng = np.random.default_rng(0)
    lk = {}
    for v in condition.variables():
        M = rng.standard_normal(v.shape(plant.n))
        lk[v.name] = M + M.T if v.symmetric else M
    pos = [int(np.shape(M)[0]) for _, M in condition.positive(lk, NUMPY)]
    cones = [("psd", k) for k in pos] + [("psd", k + extra_order) for k in orders] + [("nonneg", 1)]
    return size + extra_unknowns, cones


def check_sdp_memory(plant, condition: Condition, h_max: float, d: float | None, what: str = "analysis", *, chain=None,
                     extra_unknowns: int = 0, extra_order: int = 0, structured: bool = False) -> None:
    """Refuse up front an SDP (:func:`sdp_shape`) whose solver memory estimate exceeds the budget
    (:func:`jaxdelay.lmi._solvers.check_memory`: one line naming the setting, ``InputError``; ``structured``: the
    SDP is this module's fixed-gain data, whose factors CVXOPT's structured KKT solver uses)."""
    unknowns, cones = sdp_shape(plant, condition, h_max, d, extra_unknowns=extra_unknowns, extra_order=extra_order)
    check_memory(unknowns, cones, what, chain, structured)
