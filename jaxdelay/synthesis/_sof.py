"""The default method on one plant (Parlakci 2023, Theorems 1–2 / Corollaries 1–2; the system itself, or its augmentation for DOF).

A batched JAX screen of random gains picks starting points; a fixed-gain SDP (in balanced coordinates) gives each a
verified starting certificate; the convex-overbounding descent lowers γ monotonically; the end point is verified
exactly (:func:`jaxdelay.verify`) and, if it does not pass, re-certified by a fixed-gain SDP. A poor design is continued
in h_max from a design at a smaller delay bound.
"""
from __future__ import annotations

import math
import time


from .._system import is_collapsed_to_sof
from ..certificate import condition_name
from ..lmi.analysis import balancing_transform
from ..types import SolveCount
from . import _warm
from ._options import DescentOptions, DesignOptions
from ._default import descend
from ._result import DesignResult
from ._start import search_start
from ._warm import _within_bound, _into_bound, _warm_T, _warm_certificate
from ._result import adopt
from ._probes import _descend_starts
from ._ray import _ray_refine, _ray_search



DEFAULT_MAX_ITER = 60  # budget of descent iterations in all (DOF: half for its SOF, half for itself); most designs stop
# earlier, on the convergence test of :func:`._default.converged`


# earlier, on the convergence test of :func:`._default.converged`


# earlier, on the convergence test of :func:`._default.converged`



def _design_sof(system, plant, dof, h_max, d, gamma, opts: DesignOptions, count: SolveCount, *, warm_F=None,
                start_cert=None, stall=None, tol=None):
    """The default method on ``plant`` (the system itself, or its augmentation for DOF). Every SDP it
    solves is added to ``count``, which the result reports (shared by the stages of one design). ``stall``,
    ``tol``: the descent's stall test and convergence window (:func:`._probes._descend_starts`), None for the
    defaults."""
    t0 = time.perf_counter()
    cond = condition_name(dof, d is not None)
    log, notes = [], []
    # 1. starting certificates: the given one, the warm start, the screened gains
    candidates, screened = _starting_certificates(system, plant, dof, h_max, d, cond, gamma, opts, warm_F, start_cert,
                                                  count)
    start_info = {"screened": len(screened), "certified_starts": len(candidates)}
    if not candidates:
        cont = None if not opts.explore else _continuation(system, plant, dof, h_max, d, cond, screened, opts, count)
        if cont is None:
            why = "" if not opts.explore else ", even by continuation from smaller h_max"
            return DesignResult(False, None, h_max, d, None, 0, [], "infeasible_start", time.perf_counter() - t0, None,
                                [f"no starting gain could be certified at this h_max{why}"], "default", cond, count, log,
                                None, notes, start_info)
        c, it_c = cont
        candidates.append((c, "continuation in h_max"))
        log.append({"phase": "continuation", "iterations": it_c})
    candidates.sort(key=lambda x: x[0].gamma)
    # 2. probe the best few starts, continue the best one until it converges, polish with a last analysis
    run = _descend_starts(system, plant, dof, candidates[: max(opts.starts, 1)], h_max, d, gamma,
                          opts.budget(DEFAULT_MAX_ITER), cond, opts, count, stall=stall, tol=tol)
    if run["origin"] is not None:
        start_info["chosen"] = run["origin"]
    return _sof_result(system, dof, h_max, d, gamma, cond, run, count, log + run["log"], notes + run["notes"],
                       start_info, t0)



POOR_GAP = 1e-2     # a design is "poor" when its γ exceeds its gain's constant-delay lower bound by more than this ...


POOR_GAP = 1e-2     # a design is "poor" when its γ exceeds its gain's constant-delay lower bound by more than this ...
H_BACK = (0.9,)      # ... and fewer than ``starts`` starts certified: designs at these fractions of h_max are tried
# (one: on own:1, where the gap is the condition's conservatism, each probe is a wasted design) ...


# (one: on own:1, where the gap is the condition's conservatism, each probe is a wasted design) ...
H_UP_STEPS = 3      # ... and the first that is not poor is continued up to h_max in this many steps (halved on failure)



def _design_sof_h(system, h_max, d, gamma, opts: DesignOptions, count, warm_F):
    """The SOF design at h_max (:func:`_design_sof`), continued in h_max when it is poor (:func:`_poor`):
    a certificate at a smaller h_max is not valid at h_max, but its gain is a start there that the start
    search at h_max alone may not find (Example 1: the LMI wants |F| ~ 10⁴ in one direction). Designs at
    ``H_BACK`` fractions of h_max are tried (cold, as this one); the first that is not poor is walked up
    to h_max (:func:`_walk_designs_up`). Returns the better certified result; the record is in
    ``extra["h_continuation"]``."""
    r = _design_sof(system, system, False, h_max, d, gamma, opts, count, warm_F=warm_F)
    poor, gap = _poor(system, r, h_max, gamma, opts)
    if not poor:
        return r
    rec = {"trigger": "no certificate" if gap is None else f"γ / lower bound = {1 + gap:.4g}", "probes": [],
           "steps": [], "gamma": None}
    r.extra["h_continuation"] = rec
    t0 = time.perf_counter()
    for frac in H_BACK:
        h0 = h_max * frac
        r0 = _design_sof(system, system, False, h0, d, None, opts, count, warm_F=warm_F)
        p0, g0 = _poor(system, r0, h0, None, opts, gap_needed=True)
        rec["probes"].append({"h_max": h0, "gamma": r0.gamma, "gap": g0})
        if r0.certified and not p0 and (gap is None or g0 < gap / 2):
            break
    else:
        rec["wall_time"] = time.perf_counter() - t0
        return r
    c = _walk_designs_up(system, r0.certificate, h0, h_max, d, gamma, opts, count, rec["steps"])
    rec["wall_time"] = time.perf_counter() - t0
    if c is None or (r.certified and c.gamma >= r.gamma) or (not r.certified and r.certificate is not None
                                                             and c.gamma >= r.certificate.gamma):
        return r
    rec["gamma"] = c.gamma
    adopt(r, c, gamma)
    r.notes.append(f"continued in h_max from the design at h_max = {h0:.4g} (γ {r0.gamma:.6g}): "
                   f"γ {c.gamma:.6g} here ({rec['trigger']} before)")
    return r



def _poor(system, r, h_max, gamma, opts: DesignOptions, gap_needed: bool = False):
    """(poor, relative gap of γ over its gain's constant-delay lower bound or None): a design is poor when
    it reached no requested γ and either certified nothing or certified γ > (1 + POOR_GAP) × that lower
    bound with fewer than ``opts.starts`` certified starts (the start search struggled). Never for a
    design that explores nothing (continuation steps, sweeps). The gap is None, not computed, for a design
    with enough certified starts unless ``gap_needed``."""
    if not opts.explore or (r.certified and gamma is not None):
        return False, None
    if r.certificate is None:
        return True, None
    few = (r.start or {}).get("certified_starts", 0) < max(opts.starts, 1)
    if not few and not gap_needed:   # not poor whatever the gap: its lower bound (18 s at n = 16) is not computed
        return False, None
    from ..bounds import frozen_norm

    lb = frozen_norm(system, r.certificate.gain(), h_max)
    gap = r.certificate.gamma / lb - 1 if math.isfinite(lb) and lb > 0 else None
    return gap is not None and gap > POOR_GAP and few, gap



def _walk_designs_up(system, cert, h0, h_max, d, gamma, opts: DesignOptions, count, steps):
    """From ``cert`` at h0 < h_max to h_max in H_UP_STEPS steps: at each, the last gain is certified at the
    next h_max (balanced by the last P) and a design descends from that certificate (no exploration); a
    step whose jump does not certify is halved (at most 4 times in a row). Returns the certificate at
    h_max or None; ``steps`` receives (h_max, γ) of each step."""
    cond = condition_name(False, d is not None)
    h, step, fails = h0, (h_max - h0) / H_UP_STEPS, 0
    sub = opts.with_(explore=False, starts=1, max_iter=opts.budget(30), warm_start=None)
    while h < h_max * (1 - 1e-12):
        nxt = h_max if h + step >= h_max * (1 - 1e-9) else h + step
        cj, _ = _warm._cert_start(system, system, cert.gain(), False, nxt, d, cond, count, T=balancing_transform(cert.P))
        if cj is None:
            fails += 1
            if fails > 4:
                return None
            step /= 2
            continue
        fails = 0
        rj = _design_sof(system, system, False, nxt, d, gamma if nxt >= h_max else None, sub, count, start_cert=cj)
        cert = rj.certificate if rj.certificate is not None and rj.certificate.gamma < cj.gamma else cj
        if nxt >= h_max:  # the descent stalls where the LMI wants a larger |F| (see _ray._RayProbe.climb) ...
            cr = _ray_refine(system, system, False, nxt, d, cond, cert, opts, count)
            if cr is not None:  # ... and goes on from the scaled gain
                rr = _design_sof(system, system, False, nxt, d, gamma, sub, count, start_cert=cr)
                cert = rr.certificate if rr.certificate is not None and rr.certificate.gamma < cr.gamma else cr
        h = nxt
        steps.append((h, cert.gamma))
        if opts.progress:
            opts.progress({"iteration": 0, "gamma": cert.gamma, "lambda": None, "phase": f"continuation h_max={h:.4g}"})
    return cert



def _starting_certificates(system, plant, dof, h_max, d, cond, gamma, opts: DesignOptions, warm_F, start_cert, count):
    """(candidates [(cert, origin)], screened gains [(lower bound, F)]) of step 1."""
    candidates = []
    if start_cert is not None:
        candidates.append((start_cert, "sof embedding"))
    if warm_F is not None:
        c = _warm_certificate(system, opts.warm_start, warm_F, h_max, d, cond)
        if c is None:
            c, _ = _warm._cert_start(system, plant, warm_F, dof, h_max, d, cond, count)
        T = None if c is not None else _warm_T(opts.warm_start, warm_F, plant)
        if T is not None:  # the user's coordinates failed: those the warm start's P balances
            c, _ = _warm._cert_start(system, plant, warm_F, dof, h_max, d, cond, count, T=T)
        if c is not None:
            candidates.append((c, "warm start"))
    screened = []
    if start_cert is None and not (candidates and gamma is not None and candidates[0][0].gamma <= gamma) \
            and (opts.explore or not candidates):
        screened = _screen(system, plant, dof, h_max, d, cond, opts, warm_F, candidates, count)
    if opts.explore and candidates and start_cert is None:
        candidates += _ray_search(system, plant, dof, h_max, d, cond, candidates, opts, count)
    return candidates, screened



def _screen(system, plant, dof, h_max, d, cond, opts: DesignOptions, warm_F, candidates, count):
    """The batched screen's best gains (scaled into the gain bound); those that certify are appended
    to ``candidates`` until there are ``opts.starts``. Returns the screened [(lower bound, F)]."""
    st = opts.structure
    screened = search_start(plant, h_max, keep=max(opts.starts, 1) + 2, seed=opts.seed,
                            around=None if warm_F is None else warm_F, structure=st)
    screened = [(lb, _into_bound(F, opts.gain_bound, opts.gain_bound_kind)) for lb, F in screened]
    if st is not None:  # scaling into the bound moved the fixed entries: back onto the structure
        screened = [(lb, st.project(F)) for lb, F in screened]
    for lb, F in screened:
        if not _within_bound(F, opts.gain_bound, opts.gain_bound_kind):
            continue
        c, _ = _warm._cert_start(system, plant, F, dof, h_max, d, cond, count, exact=not _warm._ranked(plant))
        if c is not None:
            candidates.append((c, f"screen (lower bound {lb:.4g})"))
        if len(candidates) >= opts.starts:
            break
    return screened



def _sof_result(system, dof, h_max, d, gamma, cond, run, count, log, notes, start_info, t0) -> DesignResult:
    """The DesignResult of the descent ``run`` (see :func:`_descend_starts`)."""
    best_cert = run["cert"]
    ok = best_cert is not None and (gamma is None or best_cert.gamma <= gamma * (1 + 1e-9))
    reasons = [] if ok else ([f"best certified γ {best_cert.gamma:.6g} is above the requested {gamma:.6g}"] if best_cert else
                             ["no certificate"])
    collapsed = None
    if dof and best_cert is not None:
        collapsed = is_collapsed_to_sof(best_cert.gain(), system.m, system.p, rtol=1e-7)
    return DesignResult(ok, best_cert.gamma if best_cert else None, h_max, d, best_cert, run["iterations"], run["history"],
                        "certified" if ok else "not_certified", time.perf_counter() - t0,
                        best_cert.controller if best_cert else None, reasons, "default", cond, count, log, collapsed,
                        notes, start_info, convergence=run["convergence"])





def _continuation(system, plant, dof, h_max, d, cond, screened, opts: DesignOptions, count):
    """No start certifies at h_max: certify one at a smaller h_max, then walk h_max up, descending at each.
    Returns (certificate at h_max, iterations) or None."""
    for lb, F in screened[:3]:
        c, h = _certify_below(system, plant, F, dof, h_max, d, cond, count)
        if c is None:
            continue
        c, h, iters = _walk_up(system, plant, dof, c, h, h_max, d, cond, opts, count)
        if h >= h_max and c is not None:
            return c, iters
    return None



def _certify_below(system, plant, F, dof, h_max, d, cond, count):
    """(certificate, h) of ``F`` at the first of h_max/2, h_max/4, … (eight halvings) where it certifies,
    or (None, h) when none does."""
    h, c = h_max, None
    for _ in range(8):
        h *= 0.5
        c, _ = _warm._cert_start(system, plant, F, dof, h, d, cond, count)
        if c is not None:
            break
    return c, h



def _walk_up(system, plant, dof, c, h, h_max, d, cond, opts: DesignOptions, count):
    """From a certificate at h < h_max, descend a little and certify at a larger h (×1.5, the factor
    halved towards 1 on failure) until h_max. Returns (last certificate, its h, descent iterations)."""
    iters, factor, progress = 0, 1.5, opts.progress
    while h < h_max:
        Fc, vals, hs, lg, ns = descend(plant, c.gain(), c.point.values(), h, d,
                                       DescentOptions.of(opts, max_iter=8, it0=iters))
        iters += len(lg)
        count += ns
        hn = min(h_max, h * factor)
        cn, _ = _warm._cert_start(system, plant, Fc, dof, hn, d, cond, count)
        if cn is None:
            factor = 1 + (factor - 1) / 2
            if factor < 1.02:
                break
            continue
        c, h = cn, hn
        if progress:
            progress({"iteration": iters, "gamma": c.gamma, "lambda": None, "phase": f"continuation h_max={h:.4g}"})
    return c, h, iters
