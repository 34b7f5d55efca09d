"""Defaults shared by the library and the command line: one place, so that the two never drift.

Each is the default of a library function's argument and of the CLI flag that sets it.
"""
from __future__ import annotations

INTERIOR_SAMPLES = 2000
"""verify: polytope interior points sampled (float64 evidence, never a proof) when the closed loop is not
affine in the polytope weights. Decision-only calls inside the package pass 0: such a certificate is not
certified either way, the samples only locate the failure."""

ANALYSIS_MAX_H_RTOL = 1e-3
"""max_h (``analyze --largest-hmax``): relative width of the final bracket on h_max. One SDP per probe."""

DESIGN_MAX_H_RTOL = 1e-2
"""design_max_h (``design --largest-hmax``): the same for a design, whose probes are whole designs (tens of
SDPs each), so the bracket is ten times wider; the result says which width it reached."""

SDP_STRUCTURED_KKT_FROM = 200
"""Unknowns from which CVXOPT's normal equations are formed from the LMIs' Kronecker factors
(``jaxdelay.lmi._kkt``) instead of its own Cholesky KKT solver on a dense G (``jaxdelay.lmi._backends.solve_cvxopt``).
Measured (one process per size, both solvers twice on the same data, load 4–6): paper n = 8 (109 unknowns) 0.15 s
against 0.24 s structured, n = 10 (166) 0.22 against 0.21, n = 12 (235) 1.47 against 0.82–1.12, n = 16 (409) 4.0
against 1.5; Wirtinger n = 4 (121) 0.39 against 0.62–0.84, n = 6 (265) 1.5–2.2 against 1.0–1.2. Below the cut the
structured solver's Python per iteration costs more than CVXOPT's dense products of a small G."""

SDP_CVXOPT_FROM_CONE = 30
"""The SDP solver by problem size (``jaxdelay.lmi._solvers.lead_solver``): an SDP whose largest PSD block has
at least this order goes to CVXOPT first (the normal equations: a dense system of side #unknowns), a smaller
one to Clarabel (the full KKT system: a dense block of side m(m + 1)/2 per block of order m). Measured in one
process per size, fixed-gain analysis under the paper's condition (docs/sdp-scale.md): equal at block order 18
(n = 4), CVXOPT 1.2–2.5 × at 26 (n = 6, tens of milliseconds), 2.6 × at 34 (n = 8), 9 × at 66 (n = 16), 14 ×
at 98 (n = 24). The cut sits between 26 and 34 so that the paper's plants (n ≤ 4; DOF n + n_c ≤ 6, blocks
≤ 26), whose solver behaviour the test suite records, stay on Clarabel. The setting ``JAXDELAY_SDP_SOLVER``
(``auto``, ``clarabel``, ``cvxopt``) overrides it."""

SDP_MEMORY_GB = 8.0
"""The memory an SDP's solver may take, GiB (``JAXDELAY_SDP_MEMORY_GB`` overrides it): an analysis or design
whose estimated solver memory is larger refuses before it starts (``jaxdelay.lmi._solvers.check_memory``)."""
