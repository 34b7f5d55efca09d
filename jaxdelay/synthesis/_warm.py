"""What the design stages share: the gain bound, warm starts, and a gain's starting certificate by a fixed-gain SDP."""
from __future__ import annotations

import math

import numpy as np

from ..certificate import Certificate, dof_controller, sof_controller
from ..lmi import DESIGN_CHAIN
from ..lmi.analysis import balancing_transform, solve_fixed_gain
from ..types import SolveCount
from ..verification import verify



def _is_paper(condition) -> bool:
    from ..lmi.conditions import Condition, PaperCondition
    return isinstance(condition, PaperCondition) or (not isinstance(condition, Condition) and condition in (
        "theorem1", "corollary1", "theorem2", "corollary2"))



def _ctrl(system, F, dof):
    return dof_controller(F, system.m, system.p) if dof else sof_controller(F)



def _within_bound(F, gain_bound, kind):
    if gain_bound is None:
        return True
    F = np.asarray(F, float)
    v = np.linalg.norm(F, 2) ** 2 if kind == "spectral" else float(np.sum(F * F))
    return v < gain_bound



def _into_bound(F, gain_bound, kind):
    """Scale a gain into the gain bound (90 % of it) if it lies outside."""
    if gain_bound is None or _within_bound(F, gain_bound, kind):
        return F
    F = np.asarray(F, float)
    v = np.linalg.norm(F, 2) ** 2 if kind == "spectral" else float(np.sum(F * F))
    return F * math.sqrt(0.9 * gain_bound / v)



def _warm_gain(warm_start, dof, nc):
    if warm_start is None:
        return None
    cert = getattr(warm_start, "certificate", warm_start)
    if not isinstance(cert, Certificate):
        return None
    if cert.is_dof != dof:
        return None
    F = cert.gain()
    if dof and cert.controller.get("nc") != nc:
        return None
    return F



def _warm_T(warm_start, warm_F, plant):
    """The balanced coordinates T = P^{-1/2} of the warm start's certificate when ``warm_F`` is its gain on
    this plant (a neighbour's certificate along h_max: its P balances this SDP too, where the user's
    coordinates may fail for large gains); None otherwise (the SDP starts in the user's coordinates)."""
    cert = getattr(warm_start, "certificate", warm_start)
    if not isinstance(cert, Certificate) or cert.P is None or not np.array_equal(cert.gain(), warm_F):
        return None
    P = np.asarray(cert.P, float)
    return balancing_transform(P) if P.shape == (plant.n, plant.n) else None



def _warm_certificate(system, warm_start, warm_F, h_max, d, cond: str, d_min=None):
    """The warm start itself when it certifies this very problem, no SDP needed: a certificate of the gain
    ``warm_F`` at this h_max, d and d_min under the condition named ``cond`` that the exact verifier
    accepts (a sweep hands each column its neighbour's controller already analysed at the column's
    h_max). None otherwise."""
    cert = getattr(warm_start, "certificate", warm_start)
    if not isinstance(cert, Certificate) or cert.condition != cond or cert.h_max != h_max or cert.d != d \
            or cert.d_min != d_min or not np.array_equal(cert.gain(), warm_F):
        return None
    return cert if verify(system, cert, interior_samples=0).certified else None



RANK_BY_FLOAT_FROM_N = 9
"""Plant orders (of the LMI's plant) from which a design's screened starts and ray probes are float-checked only
(:func:`_cert_start` with ``exact=False``): they are only ranked, and the exact verifier decides the one a design
keeps (:func:`jaxdelay.lmi.analysis.verified_certificate`). At n = 16 the exact verification of a candidate costs
2–5 s (order-66 blocks), 13 of them 28 s of a 202 s design (load 2–4); the paper's plants (n ≤ 4) stay exact."""


def _ranked(plant) -> bool:
    """Whether candidates on ``plant`` are float-checked (:data:`RANK_BY_FLOAT_FROM_N`)."""
    return plant.n >= RANK_BY_FLOAT_FROM_N


def _cert_start(system, plant, F, dof, h_max, d, cond, count: SolveCount, T=None, exact=True):
    """(certificate or None, reasons) of a fixed-gain SDP for ``F`` (first in the coordinates x = T x̃
    when ``T`` is given); its solves are added to ``count``. ``exact=False``: the certificate is float-checked
    only (no proof, see :data:`RANK_BY_FLOAT_FROM_N`)."""
    out = solve_fixed_gain(system, plant, F, _ctrl(system, F, dof), h_max, d, None, cond, T=T, chain=DESIGN_CHAIN,
                           exact=exact)
    count += out.count
    return out.cert, out.reasons



def _sof_part(warm_start, system):
    cert = getattr(warm_start, "certificate", warm_start)
    if isinstance(cert, Certificate) and cert.is_dof:
        return cert.gain()[: system.m, : system.p]
    return None



def _same_plant(cert) -> dict:
    """The ``system_sha256`` stamp of ``cert`` (the DOF embedding is for the same plant)."""
    return {k: cert.extra[k] for k in ("system_sha256",) if k in cert.extra}
