"""The LMI layer: conditions (backend-neutral, :mod:`.conditions`), the cvxpy and conic problems built on
them, the solver chains, and the fixed-gain analyses (:mod:`.analysis`). With synthesis, the only part of
jaxdelay that imports cvxpy.

The names below are the layer's surface for the layers above it (synthesis, sweeps); they load on first
access, so ``import jaxdelay.lmi.conditions`` (which the certificates need) does not import cvxpy.
"""
from __future__ import annotations

import importlib

_LAZY = {
    # solver chains and statuses (:mod:`._solvers`)
    "DESIGN_CHAIN": "._solvers", "SOLUTION_PRESENT": "._solvers", "INACCURATE": "._solvers",
    "INFEASIBLE": "._solvers", "ConicData": "._solvers", "solve": "._solvers", "solve_data": "._solvers",
    # conic data written from a condition's builder (:mod:`._conic`)
    "STACKED": "._conic", "Stack": "._conic", "full_basis": "._conic", "stack": "._conic", "svec": "._conic",
    "sym_basis": "._conic", "check_sdp_size": "._conic", "check_sdp_memory": "._conic",
    # per-shape caches, the exact embedding of one condition's certificate into another's
    "cached": "._cache", "embed_certificate": "._embed",
}

__all__ = sorted([*_LAZY, "solvers"])


def __getattr__(name):
    if name == "solvers":  # the solver chains as a module: callers (and tests) see one solve() to patch
        value = importlib.import_module("._solvers", __name__)
        globals()[name] = value
        return value
    if name in _LAZY:
        value = getattr(importlib.import_module(_LAZY[name], __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'jaxdelay.lmi' has no attribute {name!r}")
