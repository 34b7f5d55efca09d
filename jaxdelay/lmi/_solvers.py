"""Solver calls with fallbacks, statuses grouped in one place, and a record of every attempt.

A solver's "optimal" is not a certificate: results from here always go through the verifier.
"""
from __future__ import annotations

import dataclasses
import functools
import math
import os
import time
import warnings

import cvxpy as cp
import numpy as np
import scipy.sparse as sp

from .. import _defaults, _interrupt, _native
from .._interrupt import raise_if_pending
from . import _backends
from ..errors import InputError

SOLUTION_PRESENT = (cp.OPTIMAL,)
INACCURATE = (cp.OPTIMAL_INACCURATE, cp.INFEASIBLE_INACCURATE, cp.UNBOUNDED_INACCURATE, getattr(cp, "USER_LIMIT", "user_limit"))
INFEASIBLE = (cp.INFEASIBLE, cp.UNBOUNDED)


@functools.lru_cache(maxsize=1)
def _installed() -> tuple[str, ...]:
    return tuple(cp.installed_solvers())


def available_solvers() -> list[str]:
    """The solvers cvxpy finds installed, looked up once per process (cvxpy imports each candidate's
    module to tell: ~1 ms a call, paid by every SDP of a design before this cache)."""
    return list(_installed())


def default_chain() -> list[str]:
    """Clarabel first; then MOSEK if installed; SCS last (first-order, less accurate)."""
    inst = set(available_solvers())
    return [s for s in ("CLARABEL", "MOSEK", "SCS") if s in inst]


SCS_IF_NO_POINT = "SCS_IF_NO_POINT"
"""A chain entry: SCS (as the ``"SCS"`` entry), tried only when no earlier solver of the chain returned a
point or an inaccurate status. After an inaccurate status :func:`solve` keeps that first point anyway
(an inaccurate SCS point never replaces it), so the full ``"SCS"`` entry can change the outcome there only
by a clean ``optimal``; where nothing came back, SCS's point is the only P the next balancing round has."""

DESIGN_CHAIN = ("CLARABEL", SCS_IF_NO_POINT)
"""The chain of the fixed-gain SDPs inside a design (start certificates, the end point's analysis, the
descent's re-certification, DOF controller certification). Measured over Examples 1–3 and the own plants
(every SCS fallback of a design, 38 of them): SCS returned ``optimal_inaccurate`` every time, never a clean
``optimal``; after an inaccurate Clarabel status its point was never the one kept, so that SCS solve (~1–3
s) was pure cost; after a Clarabel ``solver_error`` its rough P balanced the next round into a certificate
(Example 1) or verified itself (own:3, own:4), so SCS stays there. :func:`analyze` keeps the full chain
(:func:`default_chain`); a user-given chain (``analyze(chain=...)``, Algorithm 1's options) is used as given."""

SOLVER_OPTIONS = {
    "CLARABEL": {},
    "SCS": {"eps": 1e-9, "max_iters": 20000},  # a last resort: more iterations rarely make its point verify
    SCS_IF_NO_POINT: {"eps": 1e-9, "max_iters": 20000},  # as "SCS" (see SCS_IF_NO_POINT)
    "MOSEK": {},
}


@dataclasses.dataclass
class Attempt:
    solver: str
    status: str
    solve_time: float  # the solver's own time, as it reports it
    wall_time: float  # including cvxpy's compile/unpack
    objective: float | None = None
    error: str | None = None
    iterations: int | None = None


SCS_SIGINT = -5  # SCS's status when a SIGINT arrived during its solve


def _solve_scs(problem: cp.Problem, **opts) -> None:
    """``problem.solve(solver="SCS")``, through cvxpy's three documented steps so that SCS's own status is
    seen: SCS catches SIGINT during a solve with a handler of its own (Python's never runs) and returns
    status −5, which cvxpy reports as a solver error. That interrupt is the user's: it is re-raised as
    ``KeyboardInterrupt`` with the program's flag set (:mod:`jaxdelay._interrupt`)."""

    data, chain, inverse = problem.get_problem_data(cp.SCS, **{k: v for k, v in opts.items() if k in ("canon_backend",)})
    solver_opts = {k: v for k, v in opts.items() if k != "canon_backend"}
    raw = _native.call(chain.solver.solve_via_data, data, False, False, solver_opts)
    info = raw.get("info", {}) if isinstance(raw, dict) else {}
    if info.get("status_val", info.get("statusVal")) == SCS_SIGINT:
        _interrupt._pending = True
        raise KeyboardInterrupt
    problem.unpack_results(raw, chain, inverse)


def solve(problem: cp.Problem, chain: list[str] | None = None, *, accept_inaccurate: bool = True, **kw) -> tuple[str, list[Attempt]]:
    """Solve, falling back along ``chain`` on failure. Returns (final status, attempts).

    The first attempt whose status is optimal stops the chain. An inaccurate status is kept as a
    candidate (its point may still verify) but the next solver is tried; the best of the
    candidates is left loaded in the problem's variables.
    """
    chain = chain or default_chain()
    attempts: list[Attempt] = []
    snapshot = None  # variable values of the best inaccurate attempt so far
    for name in chain:
        # a Ctrl-C the solver's C loop or a gc callback swallowed is acted on here, between
        # solves (a no-op unless the CLI installed its handler)
        raise_if_pending()
        if name == SCS_IF_NO_POINT and snapshot is not None:
            continue  # an earlier inaccurate status is kept whatever an inaccurate SCS point says
        t0 = time.perf_counter()
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                if name in ("SCS", SCS_IF_NO_POINT):
                    _solve_scs(problem, **SOLVER_OPTIONS[name], **kw)
                else:
                    _native.call(problem.solve, solver=name, **SOLVER_OPTIONS.get(name, {}), **kw)
            status = problem.status
            err = None
        except (cp.error.SolverError, ArithmeticError, ValueError) as e:
            status, err = "solver_error", f"{e.__class__.__name__}: {str(e)[:200]}"
        wall = time.perf_counter() - t0
        st = getattr(problem, "_solver_stats", None)
        solve_time = float(st.solve_time) if (st is not None and st.solve_time is not None and err is None) else float("nan")
        obj = problem.value if err is None and status in SOLUTION_PRESENT + INACCURATE else None
        attempts.append(Attempt("SCS" if name == SCS_IF_NO_POINT else name, status, solve_time, wall,
                                None if obj is None else float(obj), err))
        if status in SOLUTION_PRESENT or status in INFEASIBLE:
            return status, attempts
        if status in INACCURATE and accept_inaccurate and snapshot is None:
            snapshot = (status, {v: v.value for v in problem.variables()})
    # nothing clean: leave the first inaccurate point loaded (it may still verify)
    if snapshot is not None:
        for v, val in snapshot[1].items():
            v.save_value(val)  # no validation: a NaN point must come back as NaN (and be rejected), not raise
        return snapshot[0], attempts
    # Nothing usable: leave no point behind. A cached problem would otherwise still hold the
    # variable values of an earlier, unrelated solve, and callers would verify those.
    for v in problem.variables():
        v.value = None
    return attempts[-1].status if attempts else "no_solver", attempts


@dataclasses.dataclass
class ConicData:
    """min c'x subject to b − A x ∈ K, in Clarabel's form: ``cones`` is a list of ("psd", k) (the upper
    triangle, column-major, off-diagonal entries scaled by √2), ("nonneg", k) and ("soc", k), in the
    order of A's rows."""

    c: np.ndarray
    A: "sp.csc_matrix"
    b: np.ndarray
    cones: list
    structure: object = None
    """None, or a callable giving the LMIs' Kronecker factors (:class:`jaxdelay.lmi._kkt.Structure`, or None when
    the builder does not trace): CVXOPT then forms its normal equations from them (:mod:`._kkt`)."""


SOLVER_SETTING = "JAXDELAY_SDP_SOLVER"
"""The environment setting that overrides the size rule: ``auto`` (the default: :data:`jaxdelay._defaults.SDP_CVXOPT_FROM_CONE`),
``clarabel`` or ``cvxopt`` (every SDP whose chain Clarabel leads goes to that solver first)."""

MEMORY_SETTING = "JAXDELAY_SDP_MEMORY_GB"
"""The environment setting of the solver memory budget in GiB (default :data:`jaxdelay._defaults.SDP_MEMORY_GB`)."""

SIZED = ("CLARABEL", "CVXOPT")  # the solvers the size rule chooses between


def setting() -> str:
    """The solver setting (``auto``, ``clarabel`` or ``cvxopt``), checked.

    Raises
    ------
    InputError
        On any other value (field: the setting's name).
    """
    return _backends.checked_choice(SOLVER_SETTING, ("auto", "clarabel", "cvxopt"))


def largest_cone(cones) -> int:
    """The order of the largest PSD block of a cone list (0 when there is none)."""
    return max((k for kind, k in cones if kind == "psd"), default=0)


def lead_solver(cones, chain) -> str | None:
    """The solver that gets conic data first: for a chain Clarabel leads, CVXOPT when the largest PSD block has
    order ≥ :data:`jaxdelay._defaults.SDP_CVXOPT_FROM_CONE` (or the setting :data:`SOLVER_SETTING` says
    ``cvxopt``) and CVXOPT is installed, else Clarabel; for any other chain its first entry (a chain led by SCS or
    MOSEK is the caller's choice)."""
    if not chain:
        return None
    if chain[0] != "CLARABEL":
        return chain[0]
    how = setting()
    big = largest_cone(cones) >= _defaults.SDP_CVXOPT_FROM_CONE
    if (how == "cvxopt" or (how == "auto" and big)) and _cvxopt_installed():
        return "CVXOPT"
    return "CLARABEL"


@functools.lru_cache(maxsize=1)
def _cvxopt_installed() -> bool:
    try:
        import cvxopt  # noqa: F401
    except ImportError:  # pragma: no cover - a dependency; a broken install falls back to Clarabel
        return False
    return True


def memory_estimate(unknowns: int, cones, solver: str, structured: bool = False) -> int:
    """Bytes the solver holds at its peak for an SDP of ``unknowns`` unknowns and ``cones`` (("psd", k), ("nonneg",
    k), …). Clarabel: its KKT matrix and factor, 32 bytes per entry of each PSD block's dense k(k + 1)/2 square
    (values and indices, matrix and factor) and 16 per entry of A (dense in the large blocks). CVXOPT: G dense,
    k² rows per PSD block (two copies: G and its scaled copy) and the normal matrix, 8 bytes an entry. Checked
    against measured peaks in docs/sdp-scale.md (n = 16 and 24 under the paper's condition). CVXOPT with the
    structured KKT solver (``structured``, :mod:`._kkt`: no dense G): the normal matrix five times (assembled,
    CVXOPT's copy and factor, the Gram products of its pairs of LK matrices) and ~50 vectors of the cones' k²
    entries (measured over the start of the solve: Wirtinger n = 16 102 MiB against 143 estimated, n = 24 640 MiB
    against 673)."""
    tri = [k * (k + 1) // 2 if kind == "psd" else k for kind, k in cones]
    if solver == "CVXOPT":
        full = sum(k * k if kind == "psd" else k for kind, k in cones)
        if structured:
            return int(8 * (5 * unknowns * unknowns + 50 * full))
        return int(8 * (2 * full * unknowns + 2 * unknowns * unknowns))
    return int(32 * sum(t * t for (kind, _), t in zip(cones, tri) if kind == "psd") + 16 * sum(tri) * unknowns)


def memory_budget() -> int:
    """The solver memory budget in bytes (:data:`MEMORY_SETTING`, default :data:`jaxdelay._defaults.SDP_MEMORY_GB`).

    Raises
    ------
    InputError
        When the setting is not a positive number.
    """
    v = os.environ.get(MEMORY_SETTING)
    try:
        gb = _defaults.SDP_MEMORY_GB if v is None or not v.strip() else float(v)
    except ValueError:
        gb = float("nan")
    if not (math.isfinite(gb) and gb > 0):
        raise InputError(f"{MEMORY_SETTING} must be a positive number of GiB, got {v!r}", field=MEMORY_SETTING)
    return int(gb * 2 ** 30)


def check_memory(unknowns: int, cones, what: str, chain=None, structured: bool = False) -> None:
    """Refuse, before anything is built, an SDP whose solver would need more than the budget.

    Parameters
    ----------
    unknowns : int
        The SDP's scalar unknowns.
    cones : list of (str, int)
        Its cones, as :class:`ConicData` lists them.
    what : str
        What the SDP is, for the message ("analysis", "design step").
    chain : list of str, optional
        The solver chain (None: the default); the estimate is of the solver :func:`lead_solver` picks.
    structured : bool
        The SDP's data carry Kronecker factors (a fixed-gain analysis): CVXOPT's estimate is then the structured
        KKT solver's where :func:`jaxdelay.lmi._backends.uses_structured_kkt` says it is used.

    Raises
    ------
    InputError
        One line with the estimate, the budget and the setting that raises it (field :data:`MEMORY_SETTING`);
        a bad value of the solver or KKT setting (:data:`SOLVER_SETTING`, ``JAXDELAY_CVXOPT_KKT``).
    """
    lead = lead_solver(cones, list(chain) if chain else default_chain())
    solver = lead if lead in SIZED else "CLARABEL"
    how = _backends.kkt_setting()   # checked here, before anything is built (a bad value is a one-line error)
    structured = structured and solver == "CVXOPT" and _backends.uses_structured_kkt(unknowns, how)
    need, budget = memory_estimate(unknowns, cones, solver, structured), memory_budget()
    if need > budget:
        raise InputError(f"this {what} is an SDP of {unknowns} unknowns with PSD blocks up to order {largest_cone(cones)}: "
                         f"{'CVXOPT' if solver == 'CVXOPT' else 'Clarabel'}{' (structured KKT)' if structured else ''} "
                         f"would need about {need / 2 ** 30:.3g} GiB, "
                         f"over the budget of {budget / 2 ** 30:.3g} GiB (set {MEMORY_SETTING} to raise it)",
                         field=MEMORY_SETTING)


def sdp_starts(attempts) -> int:
    """The SDPs a list of attempts of the design chain solved: each starts with CVXOPT or Clarabel, and a Clarabel
    attempt right after CVXOPT is that SDP's fallback (:func:`solve_data`), not a new one."""
    out, prev = 0, None
    for a in attempts:
        out += a.solver == "CVXOPT" or (a.solver == "CLARABEL" and prev != "CVXOPT")
        prev = a.solver
    return out


def _direct(name: str, data: ConicData) -> tuple[str, Attempt, np.ndarray | None]:
    """One solver on the conic data itself (:mod:`._backends`): (status, attempt, x or None)."""
    raise_if_pending()
    t0 = time.perf_counter()
    fn = {"CLARABEL": lambda: _backends.solve_clarabel(data, SOLVER_OPTIONS["CLARABEL"]),
          "CVXOPT": lambda: _backends.solve_cvxopt(data)}[name]
    try:
        raw = fn()
        err = raw.error
    except (ArithmeticError, ValueError, RuntimeError) as e:  # pragma: no cover - raised on bad data only
        raw, err = _backends.Raw("solver_error", None, float("nan"), None, None), f"{e.__class__.__name__}: {str(e)[:200]}"
    present = raw.status in SOLUTION_PRESENT + INACCURATE and raw.x is not None
    att = Attempt(name, raw.status, raw.solve_time, time.perf_counter() - t0, raw.objective if present else None, err,
                  raw.iterations)
    return raw.status, att, raw.x if present else None


def solve_data(data: ConicData, chain: list[str] | None, fallback, lead: str | None = None, rescaled=None
               ) -> tuple[str, list[Attempt], np.ndarray | None]:
    """Solve conic data: the solver :func:`lead_solver` picks by size (CVXOPT or Clarabel, directly on the data:
    no modelling layer, nothing to canonicalise) when Clarabel is first in ``chain``. A CVXOPT point is returned
    whatever its status (the verifier decides; :func:`jaxdelay.lmi._fixed_gain.solve_fixed_gain` solves again with
    Clarabel when it does not verify); after CVXOPT returned no point, Clarabel on the same data; when Clarabel
    is not clean, the whole chain (Clarabel included: a different statement can succeed where the data failed) on ``fallback()`` = (a cvxpy statement of the
    same SDP, a function returning its point) (see :func:`solve`). ``lead`` overrides the size rule
    (``"CLARABEL"``: the fallback of a CVXOPT point that did not verify). ``rescaled()`` (optional) gives the same SDP
    in equilibrated rows (or None): when Clarabel is not clean on ``data``, Clarabel on it comes before the fallback
    (a clean status ends it; an inaccurate point is a candidate after any earlier one). Returns (status, attempts, point):
    x (the data's variables) from a direct solve, ``read()``'s value from the fallback, None when no point
    came back. A clean status (optimal or infeasible) ends it; an inaccurate one is kept as the candidate
    if the chain finds nothing clean."""
    chain = chain or default_chain()
    attempts: list[Attempt] = []
    candidate = None
    if chain and chain[0] == "CLARABEL":
        first = lead or lead_solver(data.cones, chain)
        tries = [(name, lambda: data) for name in dict.fromkeys([first, "CLARABEL"])]
        # Example 1 at |F| = 4.4·10⁴ (Theorem 1, h_max 1.21): Clarabel fails (solver_error) on the plain rows, whose
        # largest entries span 1 to 9.8e3 in one block, and solves the equilibrated ones (0.84 to 1); last, so that
        # a clean solve of the plain rows stays what it was
        tries += [] if rescaled is None else [("CLARABEL", rescaled)]
        for name, make in tries:
            rows = make()
            if rows is None:
                continue
            status, att, x = _direct(name, rows)
            attempts.append(att)
            if status in SOLUTION_PRESENT or status in INFEASIBLE or (name == "CVXOPT" and x is not None):
                # CVXOPT's point with an inaccurate status goes to the verifier as it is (Wirtinger at n = 12:
                # 'unknown' after 36 iterations, and it verifies); one that does not verify is solved again
                # with Clarabel by the caller (solve_fixed_gain), where Clarabel's fallbacks take minutes
                return status, attempts, x
            if x is not None and candidate is None:
                candidate = (status, x)
    if chain:
        problem, read = fallback()
        status, more = solve(problem, chain)
        attempts += more
        if status in SOLUTION_PRESENT or status in INFEASIBLE or candidate is None:
            present = status in SOLUTION_PRESENT + INACCURATE
            return status, attempts, read() if present else None
    if candidate is not None:
        return candidate[0], attempts, candidate[1]
    return (attempts[-1].status if attempts else "no_solver"), attempts, None
