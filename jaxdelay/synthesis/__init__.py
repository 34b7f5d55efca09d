"""Synthesis of SOF and DOF H∞ controllers for LPV time-delay systems (Parlakci 2023, Sections 3–5).

``design`` minimises γ (or reaches a given γ) at (h_max, d); ``design_max_h`` finds the largest
certified h_max at a given γ; ``method="paper"`` runs the paper's Algorithm 1 faithfully.
"""
from ._result import DesignResult
from ._options import DesignOptions
from ._design import design, design_max_h

__all__ = ["design", "design_max_h", "DesignOptions", "DesignResult"]
