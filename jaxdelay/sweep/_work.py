"""What a worker does for one column (h_max, d) of the grid: one SDP (fixed gain) or one design.

These are plain module-level functions of picklable arguments, so the same code runs in this
process, in local worker processes, and on Dask workers. They never raise: a failure comes back
as ``{"error": message}`` and becomes status ``error`` for the column's open points.
"""
from __future__ import annotations

import dataclasses
import math
import os
import socket
import time
import traceback


def _prepare() -> None:
    """Float64 for any JAX use in a worker; an optional per-column pause (the tests' hook for
    killing a sweep in the middle: ``JAXDELAY_SWEEP_TEST_DELAY`` seconds)."""
    try:
        import jax
        jax.config.update("jax_enable_x64", True)
    except Exception:  # pragma: no cover
        pass
    delay = os.environ.get("JAXDELAY_SWEEP_TEST_DELAY")
    if delay:
        time.sleep(float(delay))


def _worker_id() -> str:
    return f"{socket.gethostname()}:{os.getpid()}"


def _statuses(system, cert, gammas, gamma_star, why_below: str):
    """Certified at each γ ≥ γ* once the certificate re-verifies there; not_certified below."""
    from ..verification import verify

    out = []
    for i_g, g in gammas:
        if cert is not None and g >= gamma_star:
            c = dataclasses.replace(cert, gamma=float(g))
            rep = verify(system, c, interior_samples=0)
            if rep.certified:
                out.append((i_g, "certified", f"certificate of γ* = {gamma_star:.6g} verified at γ = {g:.6g}"))
            else:
                out.append((i_g, "not_certified", "certificate did not re-verify at this γ: " + "; ".join(rep.reasons)))
        else:
            out.append((i_g, "not_certified", why_below))
    return out


def fixed_gain_column(system, controller, h_max: float, d, gammas, chain=None, condition=None) -> dict:
    """Smallest certified γ of a fixed controller at (h_max, d): one SDP decides every γ of the
    column, because feasibility is monotone in γ."""
    t0 = time.perf_counter()
    try:
        _prepare()
        from ..lmi.analysis import analyze

        r = analyze(system, controller, float(h_max), d, chain=list(chain) if chain else None, condition=condition)
        gs = r.gamma if r.certified else None
        why = (f"the LMI's minimum γ for this gain is {gs:.6g}" if r.certified
               else "the LMI is not feasible for this gain: " + "; ".join(r.reasons))
        statuses = _statuses(system, r.certificate, gammas, gs if gs is not None else math.inf, why)
        return {"gamma_star": gs, "certificate": None if r.certificate is None else r.certificate.to_dict(),
                "statuses": statuses, "sdp": 1, "sdp_solves": len(r.attempts), "iterations": None,
                "wall_time": time.perf_counter() - t0, "worker": _worker_id(), "warm": None,
                "message": "" if r.certified else "; ".join(r.reasons)}
    except Exception as e:  # noqa: BLE001 - reported as status "error"
        return {"error": f"{e.__class__.__name__}: {e}", "traceback": traceback.format_exc(),
                "wall_time": time.perf_counter() - t0, "worker": _worker_id()}


def design_column(system, controller: str, nc, h_max: float, d, gammas, warm_start, options: dict) -> dict:
    """One ``design`` minimising γ at (h_max, d), warm-started from the neighbouring column.

    γ* certifies every γ ≥ γ* of the column (each re-verified at its own γ); below γ* the answer is
    open (not_certified), unless the screen proved it infeasible.
    """
    t0 = time.perf_counter()
    try:
        _prepare()
        kw = dict(options)
        if "structure" in kw:  # [design] structure: the structure names the controller's kind and order
            from ..structures import structure_from_dict
            kw["structure"] = structure_from_dict(kw["structure"])
        elif controller == "dof":
            kw["nc"] = nc
        # The neighbour's controller, analysed here (one SDP), is the warm start; it is also a
        # candidate answer: keep whichever certifies the smaller γ.
        start, solves_extra = _neighbour_start(system, warm_start, h_max, d, kw.get("condition"), kw.get("d_min"))
        r = _design_here(system, controller, h_max, d, warm_start, kw, start)
        return _design_row(system, r, start, warm_start, gammas, solves_extra, t0)
    except Exception as e:  # noqa: BLE001
        return {"error": f"{e.__class__.__name__}: {e}", "traceback": traceback.format_exc(),
                "wall_time": time.perf_counter() - t0, "worker": _worker_id(), "warm": warm_start}


def _neighbour_start(system, warm_start, h_max, d, condition, d_min=None):
    """The neighbour's controller analysed at (h_max, d): (its certificate or None, solver calls)."""
    if warm_start is None or getattr(warm_start, "controller", None) is None:
        return None, 0
    from ..lmi.analysis import analyze
    a = analyze(system, warm_start.controller, float(h_max), d, condition=condition, d_min=d_min)
    return (a.certificate if a.certified else None), len(a.attempts)


def _design_here(system, controller, h_max, d, warm_start, kw: dict, start):
    """The column's design: from the neighbour's certified controller ``start`` only when there is one
    (default method) and it is not a static gain in a DOF column, else, or when that does not certify, the
    full design."""
    from ..synthesis import design

    if start is not None and kw.get("method", "default") == "default" and not _static_in_dof(system, controller, start):
        # descend from the neighbour's certified controller only: the random start search is
        # what a warm start along h_max makes redundant, and it dominates the design time. Its
        # certificate at this h_max (``start``) is the warm start, so the design does not solve
        # that SDP again
        r = design(system, float(h_max), d, controller=controller, warm_start=start, **{**kw, "explore": False})
        if getattr(r, "certified", False):
            return r
    return design(system, float(h_max), d, controller=controller, warm_start=start if start is not None else warm_start,
                  **kw)


def _static_in_dof(system, controller, start) -> bool:
    """Whether a DOF column's neighbour controller is a static gain (B_c = C_c = 0, the SOF embedded): its
    descent alone never leaves it, so the column runs the full design, with the dynamics-started design that
    ``jaxdelay design`` runs (issue 29: a chain whose head collapsed mapped the static gain along h_max)."""
    if controller != "dof" or not getattr(start, "is_dof", False):
        return False
    from .._system import is_collapsed_to_sof
    return is_collapsed_to_sof(start.gain(), system.m, system.p, rtol=1e-7)


def _design_row(system, r, start, warm_start, gammas, solves_extra: int, t0) -> dict:
    """The column's result from the design ``r`` or the neighbour's certificate ``start``, whichever
    certifies the smaller γ (``solves_extra``: the solver calls of the neighbour's analysis)."""
    cert = r.certificate if r.certified else None
    source = "design"
    if start is not None and (cert is None or start.gamma < cert.gamma):
        cert, source = start, f"the controller designed at h_max = {warm_start.h_max:g}"
    gs = float(cert.gamma) if cert is not None else None
    why = (f"the smallest γ certified here (by {source}) is {gs:.6g}" if gs is not None
           else "the design found no certified controller: " + "; ".join(getattr(r, "reasons", []) or [str(r.status)]))
    statuses = _statuses(system, cert, gammas, gs if gs is not None else math.inf, why)
    iters = getattr(r, "iterations", None)
    # the column's "sdp_solves" counts solver calls, as a fixed-gain column's does (a result
    # without a SolveCount, e.g. another design function's: two per iteration)
    count = getattr(r, "solves", None)
    solves = (count.calls if count is not None else 2 * int(iters or 0) or 1) + solves_extra
    return {"gamma_star": gs, "certificate": None if cert is None else cert.to_dict(), "statuses": statuses,
            "sdp": 1, "sdp_solves": int(solves), "iterations": None if iters is None else int(iters),
            "wall_time": time.perf_counter() - t0, "worker": _worker_id(),
            "warm": cert if cert is not None else warm_start,
            "message": "" if cert is not None else "; ".join(getattr(r, "reasons", []) or [])}


def warm_up(design: bool = False) -> None:
    """Import what a column needs (cvxpy, the LMI builder, the verifier, and for a design column the
    synthesis) ahead of the first column."""
    import cvxpy  # noqa: F401
    from ..lmi import analysis  # noqa: F401
    from .. import verify  # noqa: F401
    if design:
        from .. import synthesis  # noqa: F401


# -- local worker processes ----------------------------------------------------------------


def init_local_worker(parent_pid: int, compile_cache=None, export_cache=None) -> None:
    """Initializer of local worker processes: float64 on, the coordinator's persistent compilation
    cache ``(folder, minimum compile time, whole-file cache)`` and exported-function cache (``jaxdelay._aot``) if it has them, and exit when the coordinator dies (so a
    ``kill -9`` of ``jaxdelay sweep`` leaves no orphans burning the CPU)."""
    import threading

    try:
        import jax
        jax.config.update("jax_enable_x64", True)
        if compile_cache and not jax.config.jax_compilation_cache_dir:
            folder, min_time, whole_files = compile_cache
            if whole_files:   # the coordinator's whole-file cache (the CLI's); else JAX's own, as the user set it
                from .. import _xla_cache
                _xla_cache.install(folder, min_time)
            else:
                jax.config.update("jax_compilation_cache_dir", folder)
                jax.config.update("jax_persistent_cache_min_compile_time_secs", min_time)
        if export_cache:
            from .. import _aot
            if _aot.cache_dir() is None:
                _aot.enable(export_cache)
    except Exception:  # pragma: no cover
        pass

    def watch():
        while True:
            time.sleep(0.5)
            if os.getppid() != parent_pid:
                os._exit(1)

    threading.Thread(target=watch, daemon=True).start()
