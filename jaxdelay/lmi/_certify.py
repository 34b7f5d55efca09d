"""The certify step: a solver's point becomes a certificate only when the exact verifier accepts it.

The verifier (:mod:`jaxdelay.verification`) sits below the LMI layer and imports only the condition
builders (:mod:`jaxdelay.lmi.conditions`); it is imported here when a point is certified, not when
this module is, so importing the solver side never loads the check it is meant to pass.
"""
from __future__ import annotations

import math

import numpy as np

from .._limits import system_sha256
from .._system import System
from ..certificate import Certificate
from ..types import LKPoint
from .conditions import Condition, get_condition


def certify_values(system: System, controller: dict, vals: dict, h_max: float, d: float | None, gamma_target: float | None,
                   condition, extra: dict | None = None, bumps=(0.0, 1e-9, 1e-7, 1e-5, 1e-3), exact: bool = True):
    """Turn solver output into a verified certificate, or say why not.

    ``condition`` is a :class:`Condition` or its name; ``vals`` maps its LK matrix names (and
    ``gamma2``) to the solver's values. Tries γ = max(γ_solver, γ_target) and a few slightly larger
    values (the verifier's exact arithmetic sees the solver's residuals); any γ the verifier
    accepts is a valid bound. Returns (certificate or None, report or None, reasons).

    ``exact=False``: the same γ's decided by :func:`jaxdelay.verification.float_check` instead (no proof; the
    report is None): the certificate carries ``extra["check"] =`` :data:`FLOAT_CHECKED`, and only
    :func:`verified_certificate` makes it a proof. For candidates that are only ranked. A point that fails the
    float check at every γ goes to the exact verifier as with ``exact=True``.
    """
    from ..verification import float_check, verify  # the verifier, loaded when a certificate is checked
    cond = condition if isinstance(condition, Condition) else get_condition(condition, dof=controller.get("kind") == "dof", d=d)
    g2 = vals.get("gamma2")
    mats = [vals.get(k) for k in cond.names()]
    if g2 is None or any(M is None for M in mats):
        return None, None, ["the solver returned no point"]
    if not all(np.all(np.isfinite(M)) for M in mats) or not math.isfinite(g2):
        return None, None, ["the solver returned NaN or Inf"]
    g_solver = math.sqrt(max(g2, 0.0))
    base = g_solver if gamma_target is None else max(g_solver, gamma_target)
    if gamma_target is not None and g_solver > gamma_target * (1 + 1e-6):
        return None, None, [f"minimum γ for this gain is {g_solver:.6g} > {gamma_target:.6g}"]
    point = LKPoint({v.name: vals[v.name] for v in cond.variables()}, g2).symmetrized(
        [v.name for v in cond.variables() if v.symmetric])

    extra = {**(extra or {}), "system_sha256": system_sha256(system)}  # the plant this proof is for
    report = None
    for b in bumps:
        g = base * (1 + b) if base > 0 else b or 1e-12
        cert = Certificate.make(cond, h_max, float(d or 0.0) if cond.rate_bound else None, g, controller, point.mats,
                                extra if exact else dict(extra, check=FLOAT_CHECKED))
        if not exact:
            if float_check(system, cert):
                return cert, None, []
            if gamma_target is not None and b > 0 and g > gamma_target * (1 + 1e-6):
                break
            continue
        report = verify(system, cert, interior_samples=0)
        if report.certified:
            return cert, report, []
        if gamma_target is not None and b > 0 and g > gamma_target * (1 + 1e-6):
            # a bump past the requested γ certifies a different claim; stop here
            break
    if not exact:
        # the float margins can sit below the check's while the exact matrices are definite (a point on the LMI's
        # boundary, formed with cancellation: n = 16, one screened start): the exact verifier decides it then
        return certify_values(system, controller, vals, h_max, d, gamma_target, cond, extra, bumps)
    return None, report, list(report.reasons) if report else ["not verified"]


FLOAT_CHECKED = "float64 only, not verified"
"""``extra["check"]`` of a certificate that :func:`certify_values` only float-checked (``exact=False``)."""


def verified_certificate(system: System, cert: Certificate | None) -> Certificate | None:
    """``cert`` when it was made verified; a float-checked one (``extra["check"]`` :data:`FLOAT_CHECKED`)
    decided by the exact verifier now, at its γ or a little above (the bumps of :func:`certify_values`);
    None when that fails or ``cert`` is None."""
    if cert is None or cert.extra.get("check") != FLOAT_CHECKED:
        return cert
    extra = {k: v for k, v in cert.extra.items() if k != "check"}
    out, _, _ = certify_values(system, cert.controller, cert.point.values(), cert.h_max, cert.d, None,
                               cert.condition_obj, extra)
    return out
