"""Fixed-gain analysis, one import away: the names of :mod:`._builders` (the cvxpy problems),
:mod:`._balancing` (coordinate changes), :mod:`._certify` (solver point → verified certificate) and
:mod:`._fixed_gain` (``analyze``, ``solve_fixed_gain``, ``max_h``), re-exported for callers that
import them from here. New code may import from those modules directly.
"""
from __future__ import annotations

from ._balancing import back_transform, balancing_of_state, balancing_transform, condition_number, lyapunov_guess, transform_system
from ._builders import (CVX_OPS, EPS, AnalysisProblem, as_condition, condition_lmis, get_problem, lmi_ge, lmi_le,
                        positive_definite, sym_var, vertex_lmis)
from ._certify import FLOAT_CHECKED, certify_values, verified_certificate
from ._mingamma import certify_at
from ._fixed_gain import (AnalysisResult, FixedGainSolve, MaxHResult, analyze, check_rate, max_h, min_gamma,
                          resolve_condition, resolve_controller, solve_fixed_gain)

__all__ = ["back_transform", "balancing_of_state", "balancing_transform", "condition_number", "lyapunov_guess", "transform_system",
           "CVX_OPS", "EPS", "AnalysisProblem", "as_condition", "condition_lmis", "get_problem", "lmi_ge", "lmi_le",
           "positive_definite", "sym_var", "vertex_lmis", "certify_values", "certify_at", "AnalysisResult", "FixedGainSolve",
           "verified_certificate", "FLOAT_CHECKED", "MaxHResult", "analyze", "check_rate", "max_h", "min_gamma", "resolve_condition",
           "resolve_controller", "solve_fixed_gain"]
