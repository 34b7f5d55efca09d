"""Batched JAX analysis of delay systems: roots, H∞ norms, simulation, screening of gains.

Everything here takes JAX or NumPy arrays, broadcasts over leading batch axes and works under
``jit`` and ``vmap`` (and ``grad`` where the value is differentiable). Nothing raises inside
batched code: undefined values are NaN or inf. The library never turns float64 on.
"""
from ._roots import rightmost_roots, spectral_abscissa, generator_matrix
from ._hinf import hinf_norm
from ._margin import delay_margin
from ._hinf_range import hinf_norm_range
from ._simulate import simulate, SimulationResult
from ._screen import (
    screen, ScreenResult, simulated_gain, GainResult, polytope_points, frozen_loops, delay_profile,
    switching_schedule,
)

# for the layers above (the start search of the designs, the frozen-loop screen, the norm design)
from ._hinf import CANDIDATES, DECADES, GRID, sigma_max  # noqa: F401
from ._hinf_range import range_details, range_rows  # noqa: F401
from ._gain_search import BATCH, HINF_BATCH, batch_sizes, score, stability_gap, warm as warm_gain_search  # noqa: F401

__all__ = ["rightmost_roots", "spectral_abscissa", "generator_matrix", "hinf_norm", "delay_margin", "hinf_norm_range", "simulate", "SimulationResult",
           "screen", "ScreenResult", "simulated_gain", "GainResult", "polytope_points", "frozen_loops",
           "delay_profile", "switching_schedule"]
# (the names of the second import block serve the layers above and are not part of the documented API)
