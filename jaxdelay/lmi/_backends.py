"""Conic data (:class:`~jaxdelay.lmi._solvers.ConicData`, Clarabel's form) handed straight to CVXOPT and SCS.

Clarabel factors the whole KKT system, in which a PSD cone of side m is a dense block of side
m(m + 1)/2: an interior-point iteration costs ~ (m²/2)³ (m = 99 at n = 24, 4950). CVXOPT's ``conelp``
eliminates the cones and factors the normal equations, a dense system of side #unknowns (901 at
n = 24), at ~ #unknowns² m² per cone to form it: far cheaper when the unknowns are few and the cones
large, which is what a fixed-gain analysis is (docs/sdp-scale.md has the measurements). SCS is
first order (one factorisation, then cheap iterations) and warm-starts; its points are rough, so it
is handed a tightened margin and the exact verifier decides, as for every solver.

Each function returns a :class:`Raw` (status in cvxpy's words, point or None, solver seconds,
iterations); nothing here verifies.
"""
from __future__ import annotations

import contextlib
import math
import time
from typing import NamedTuple

import numpy as np
import scipy.sparse as sp

from .. import _native


class Raw(NamedTuple):
    """One solver's answer on conic data: cvxpy's status word, x (None when none), seconds, iterations,
    the objective (None when no point), for SCS the (x, y, s) that warm-starts the next solve, and the error
    message of a solver that raised."""

    status: str
    x: np.ndarray | None
    solve_time: float
    iterations: int | None
    objective: float | None
    warm: tuple | None = None
    error: str | None = None


def _psd_pairs(k: int):
    """(i, j), i ≤ j, in Clarabel's svec order (upper triangle, column by column)."""
    return [(i, j) for j in range(k) for i in range(j + 1)]


def _split(data):
    """Row indices of ``data`` by cone: (nonneg rows, [soc rows], [(psd rows, side)])."""
    nonneg, soc, psd, r = [], [], [], 0
    for kind, k in data.cones:
        size = k * (k + 1) // 2 if kind == "psd" else k
        rows = np.arange(r, r + size)
        if kind == "nonneg":
            nonneg.append(rows)
        elif kind == "soc":
            soc.append(rows)
        else:
            psd.append((rows, k))
        r += size
    return (np.concatenate(nonneg) if nonneg else np.zeros(0, int)), soc, psd


# ----------------------------------------------------------------------------------------------- CVXOPT

def cvxopt_form(data):
    """(G, h, dims) of CVXOPT's ``conelp`` (G x + s = h, s ∈ K) for ``data``: nonnegative rows, then
    second-order cones, then each PSD cone as its full k × k matrix column-major with only the lower
    triangle filled (CVXOPT reads that one; an svec entry (i, j), i < j, is √2·M_ij, so it is divided
    by √2 into M_ji). Returns SciPy/NumPy arrays."""
    nonneg, soc, psd = _split(data)
    A = sp.csr_matrix(data.A)
    blocks, hs = [A[nonneg]] + [A[r] for r in soc], [data.b[nonneg]] + [data.b[r] for r in soc]
    for rows, k in psd:
        pairs = _psd_pairs(k)
        target = np.array([j + i * k for i, j in pairs])                # (j, i): the lower triangle, column-major
        scale = np.array([1.0 if i == j else 1.0 / math.sqrt(2.0) for i, j in pairs])
        S = sp.csr_matrix((scale, (target, np.arange(len(pairs)))), shape=(k * k, len(pairs)))
        blocks.append(S @ A[rows])
        hs.append(S @ data.b[rows])
    dims = {"l": len(nonneg), "q": [len(r) for r in soc], "s": [k for _, k in psd]}
    return sp.vstack(blocks).tocsc(), np.concatenate(hs), dims


CVXOPT_OPTIONS = {"abstol": 1e-7, "reltol": 1e-6, "feastol": 1e-7, "maxiters": 100}
"""``conelp``'s tolerances (CVXOPT's defaults, stated). Tighter ones (1e-8) end in status 'unknown' (a
stalled step) at n = 8 and 12 with the same point; the verifier decides either way."""


def structured_kkt(data):
    """A :class:`~jaxdelay.lmi._kkt.StructuredKKT` of ``data`` when its blocks carry Kronecker factors that reproduce
    its rows (checked at a random point, to 1e-9 relative), else None."""
    from . import _kkt

    make = getattr(data, "structure", None)
    st = make() if callable(make) else None
    if st is None:
        return None
    try:
        kkt = _kkt.StructuredKKT(data, st)
    except ValueError:
        return None
    x = np.random.default_rng(0).standard_normal(data.A.shape[1])
    ref = data.A @ x
    got, r, mats = np.empty_like(ref), 0, iter(kkt.block_matrices(x))
    for kind, k in data.cones:
        size = k * (k + 1) // 2 if kind == "psd" else k
        if kind == "psd":
            p, q, sk = _kkt.svec_pairs(k)
            got[r:r + size] = next(mats)[p, q] * sk
        else:
            got[r:r + size] = ref[r:r + size]
        r += size
    if not np.allclose(got, ref, rtol=1e-9, atol=1e-9 * (1.0 + np.abs(ref).max())):
        return None
    return kkt


KKT_SETTING = "JAXDELAY_CVXOPT_KKT"
"""``auto`` (the default: the structured KKT solver where the data carry factors and have at least
:data:`jaxdelay._defaults.SDP_STRUCTURED_KKT_FROM` unknowns), ``structured`` or ``chol`` (CVXOPT's own)."""


def kkt_setting() -> str:
    """The KKT solver setting of CVXOPT (:data:`KKT_SETTING`: ``auto``, ``structured`` or ``chol``), checked.

    Raises
    ------
    InputError
        On any other value (field: the setting's name).
    """
    return checked_choice(KKT_SETTING, ("auto", "structured", "chol"))


def checked_choice(name: str, choices: tuple[str, ...]) -> str:
    """The environment setting ``name`` (lower case; unset or empty: ``choices[0]``), one of ``choices``.

    Raises
    ------
    InputError
        On any other value (field: ``name``), in one line that lists the choices.
    """
    import os

    from ..errors import InputError

    v = os.environ.get(name, choices[0]).strip().lower() or choices[0]
    if v not in choices:
        raise InputError(f"{name} must be {', '.join(choices[:-1])} or {choices[-1]}, got {v!r}", field=name)
    return v


def uses_structured_kkt(unknowns: int, how: str | None = None) -> bool:
    """Whether CVXOPT gets the structured KKT solver for an SDP of ``unknowns`` unknowns whose data carry factors
    (``how``: the setting, default :func:`kkt_setting`)."""
    from .. import _defaults

    how = how or kkt_setting()
    return how == "structured" or (how == "auto" and unknowns >= _defaults.SDP_STRUCTURED_KKT_FROM)


def solve_cvxopt(data, options=None, kkt=None) -> Raw:
    """``cvxopt.solvers.conelp`` on ``data`` with the normal equations: from the LMIs' Kronecker factors
    (:mod:`._kkt`, G an operator) when the data carry them and ``kkt`` (default: the setting :data:`KKT_SETTING`)
    allows, else CVXOPT's Cholesky KKT solver on a dense G.

    A dense G is what CVXOPT's normal equations multiply anyway (each unknown of an analysis enters most
    entries of the large blocks); CVXOPT's sparse path is slower on it (measured)."""
    import cvxopt

    from . import _kkt

    skkt = structured_kkt(data) if uses_structured_kkt(data.A.shape[1], kkt) else None
    if skkt is not None:
        Gd, h, dims, kktsolver = skkt.G, cvxopt.matrix(skkt.h), skkt.dims, skkt.kktsolver
    else:
        G, h, dims = cvxopt_form(data)
        Gd = cvxopt.matrix(G.toarray())   # the NumPy copy is freed at once: one dense G lives, not two
        del G
        h, kktsolver = cvxopt.matrix(h), "chol"
    opts = {**CVXOPT_OPTIONS, "show_progress": False, **(options or {})}
    t0 = time.perf_counter()
    # CVXOPT reads its options from the module-level dict: set them for this call only
    old = dict(cvxopt.solvers.options)
    cvxopt.solvers.options.clear()
    cvxopt.solvers.options.update(opts)
    try:
        with (_kkt.one_blas_thread() if skkt is not None else contextlib.nullcontext()):
            sol = _native.call(cvxopt.solvers.conelp, cvxopt.matrix(np.asarray(data.c, float)),
                               Gd, h, dims, kktsolver=kktsolver)
    except (ArithmeticError, ValueError) as e:   # a singular KKT system (CVXOPT raises ArithmeticError)
        return Raw("solver_error", None, time.perf_counter() - t0, None, None, error=f"{e.__class__.__name__}: {str(e)[:200]}")
    finally:
        cvxopt.solvers.options.clear()
        cvxopt.solvers.options.update(old)
    secs = time.perf_counter() - t0
    st = sol["status"]
    x = None if sol["x"] is None else np.array(sol["x"], float).ravel()
    status = {"optimal": "optimal", "primal infeasible": "infeasible", "dual infeasible": "unbounded"}.get(st)
    if status is None:   # 'unknown': the iteration limit or a singular KKT matrix; CVXOPT still returns its last point
        status = _unknown_status(sol, opts, x)
    if status in ("infeasible", "unbounded"):
        x = None
    return Raw(status, x, secs, int(sol.get("iterations") or 0), None if x is None else float(data.c @ x))


def _unknown_status(sol, opts, x) -> str:
    """CVXOPT's 'unknown' in cvxpy's words. Near the optimum of these SDPs CVXOPT often stops on a singular
    KKT matrix with its residuals just above the tolerances (measured at n = 12, 16, 24: relative gap
    1.1e-6 and 1.1e-5 for reltol 1e-6, infeasibilities below 2e-7): within ten times every tolerance
    that is Clarabel's "almost solved" and is called ``optimal`` here (a status is no certificate either
    way, the verifier decides; an inaccurate status would only make the caller re-balance and solve
    again). Otherwise ``optimal_inaccurate`` with the point, or ``solver_error`` without one."""
    if x is None or not np.all(np.isfinite(x)):
        return "solver_error"
    gap, rel = sol.get("gap"), sol.get("relative gap")
    pinf, dinf = sol.get("primal infeasibility"), sol.get("dual infeasibility")
    close = (pinf is not None and dinf is not None and max(pinf, dinf) <= 10 * opts["feastol"]
             and ((gap is not None and gap <= 10 * opts["abstol"]) or (rel is not None and rel <= 10 * opts["reltol"])))
    return "optimal" if close else "optimal_inaccurate"


# ----------------------------------------------------------------------------------------------- SCS

def scs_form(data, tighten: float = 0.0):
    """(A, b, cone) of SCS (A x + s = b, s ∈ K) for ``data``, nonnegative rows, second-order cones,
    then PSD cones in SCS's svec (lower triangle, column by column, √2 off the diagonal: the same
    entries as Clarabel's, permuted). ``tighten`` > 0 subtracts ``tighten``·I from every PSD block
    (a margin: SCS's rough point then still leaves the verifier the strictness it checks)."""
    nonneg, soc, psd = _split(data)
    order, b_adj = [nonneg] + list(soc), []
    for rows, k in psd:
        pairs = _psd_pairs(k)
        pos = {p: t for t, p in enumerate(pairs)}
        lower = [(r, c) for c in range(k) for r in range(c, k)]          # SCS's order, entry (r, c), r ≥ c
        perm = rows[np.array([pos[(c, r)] for r, c in lower])]
        order.append(perm)
        b_adj.append((perm, np.array([1.0 if r == c else 0.0 for r, c in lower])))
    idx = np.concatenate(order)
    b = data.b.copy()
    for perm, diag in b_adj:
        b[perm] -= tighten * diag
    return (sp.csc_matrix(data.A)[idx], b[idx],
            {"l": len(nonneg), "q": [len(r) for r in soc], "s": [k for _, k in psd]})


SCS_OPTIONS = {"eps_abs": 1e-7, "eps_rel": 1e-7, "max_iters": 20000}


def solve_scs(data, *, tighten: float = 1e-6, warm=None, options=None) -> Raw:
    """SCS on ``data`` with the margin ``tighten`` (:func:`scs_form`); ``warm`` (the ``warm`` of an
    earlier :class:`Raw` of data of the same shape) starts it from that point."""
    import scs

    A, b, cone = scs_form(data, tighten)
    opts = dict(SCS_OPTIONS, **(options or {}), verbose=False)
    t0 = time.perf_counter()
    solver = scs.SCS({"A": A, "b": b, "c": np.asarray(data.c, float)}, cone, **opts)
    if warm is not None and len(warm[0]) == A.shape[1] and len(warm[1]) == A.shape[0]:
        sol = _native.call(solver.solve, warm_start=True, x=warm[0], y=warm[1], s=warm[2])
    else:
        sol = _native.call(solver.solve)
    secs = time.perf_counter() - t0
    info = sol["info"]
    st = str(info.get("status", ""))
    status = {"solved": "optimal", "solved_inaccurate": "optimal_inaccurate", "infeasible": "infeasible",
              "unbounded": "unbounded"}.get(st, "optimal_inaccurate" if "inaccurate" in st else "solver_error")
    if info.get("status_val") == -5:                  # SIGINT inside SCS: the user's interrupt
        from .. import _interrupt

        _interrupt._pending = True
        raise KeyboardInterrupt
    x = np.asarray(sol["x"], float)
    ok = status in ("optimal", "optimal_inaccurate") and np.all(np.isfinite(x))
    return Raw(status if ok or status in ("infeasible", "unbounded") else "solver_error", x if ok else None, secs,
               int(info.get("iter", 0)), float(data.c @ x) if ok else None,
               (x.copy(), np.asarray(sol["y"], float).copy(), np.asarray(sol["s"], float).copy()) if ok else None)


# ----------------------------------------------------------------------------------------------- Clarabel

def _clarabel_cones(cones):
    import clarabel

    make = {"psd": clarabel.PSDTriangleConeT, "nonneg": clarabel.NonnegativeConeT, "soc": clarabel.SecondOrderConeT}
    return [make[kind](k) for kind, k in cones]


def solve_clarabel(data, settings=None) -> Raw:
    """Clarabel on ``data`` (its own form: no conversion)."""
    import clarabel
    from cvxpy.reductions.solvers.conic_solvers.clarabel_conif import CLARABEL

    s = clarabel.DefaultSettings()
    s.verbose = False
    for k, v in (settings or {}).items():
        setattr(s, k, v)
    n = data.A.shape[1]
    t0 = time.perf_counter()
    sol = _native.call(lambda: clarabel.DefaultSolver(sp.csc_matrix((n, n)), data.c, data.A, data.b,
                                                      _clarabel_cones(data.cones), s).solve())
    status = CLARABEL.STATUS_MAP.get(str(sol.status), "solver_error")
    present = status in ("optimal", "optimal_inaccurate")
    return Raw(status, np.array(sol.x, float) if present else None, float(sol.solve_time) or time.perf_counter() - t0,
               int(sol.iterations), float(sol.obj_val) if present else None)
