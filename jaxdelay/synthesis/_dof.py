"""Dynamic (DOF) designs: the SOF design embedded exactly as the start, the descent on the augmented plant, and the
dynamics-started design (the norm-optimal controller, certified, continued in h_max where it does not certify)."""
from __future__ import annotations

import math
import time

import numpy as np

from .._system import augment, dof_to_Fbar, is_collapsed_to_sof
from ..certificate import Certificate, condition_name, dof_controller
from ..verification import verify
from ..types import SolveCount
from ._options import DesignOptions
from ._result import DesignResult
from ._warm import _within_bound, _warm_gain, _sof_part, _same_plant
from ._result import adopt, judge
from ._sof import DEFAULT_MAX_ITER, _design_sof, _design_sof_h



def _embed_sof(system, sof_cert: Certificate, nc: int):
    """The SOF certificate as a DOF one (A_c = −aI, B_c = C_c = 0): exactly the same γ (the controller
    states decouple; their blocks of Ω̂ are made negative by the choice of a and their P, Q, R, S)."""
    F = sof_cert.gain()
    m, p = system.m, system.p
    h = sof_cert.h_max
    rate = sof_cert.Q is not None
    for a, eps in ((1.0, 1e-2), (10.0, 1e-3), (1.0, 1e-4), (0.1, 1e-3)):
        Ac = -a * np.eye(nc)
        Fbar = dof_to_Fbar(Ac, np.zeros((nc, p)), np.zeros((m, nc)), F)
        def blk(M, x):
            out = np.zeros((M.shape[0] + nc,) * 2)
            out[:M.shape[0], :M.shape[0]] = M
            out[M.shape[0]:, M.shape[0]:] = x * np.eye(nc)
            return out
        s = eps / max(1.0, h * h * a * a)
        cert = Certificate(sof_cert.condition.replace("1", "2"), h, sof_cert.d, sof_cert.gamma,
                           dof_controller(Fbar, m, p),
                           {"P": blk(sof_cert.P, 1.0), "Q": blk(sof_cert.Q, eps) if rate else None,
                            "R": blk(sof_cert.R, eps), "S": blk(sof_cert.S, s)},
                           {"method": "sof embedding", **_same_plant(sof_cert)})
        if verify(system, cert, interior_samples=0).certified:
            return cert
    return None



def _design_dof(system, h_max, d, nc, gamma, opts: DesignOptions, count):
    """The default method for a DOF controller of order nc: the SOF design (half the budget), embedded
    exactly as the DOF start, then the descent on the augmented plant; never worse than that start."""
    t0 = time.perf_counter()
    warm_F = _warm_gain(opts.warm_start, True, nc)
    if not opts.explore and warm_F is not None:
        # along a sweep: continue from the neighbour's DOF controller only
        r = _design_sof(system, augment(system, nc), True, h_max, d, gamma, opts, count, warm_F=warm_F)
        r.wall_time = time.perf_counter() - t0
        return r
    sof, rest = _sof_stage(system, h_max, d, gamma, opts, count)
    dof_opts = opts.with_(max_iter=rest, explore=True)  # the DOF stage always explores around its start
    plant = augment(system, nc)
    cond = condition_name(True, d is not None)
    start = _embed_sof(system, sof.certificate, nc) if sof.certificate is not None else None
    # the dynamics-started descent gets DYN_ITER iterations (a user's max_iter in all), restarted at its stalls
    # (DYN_STALL); the convergence test ends it earlier
    dyn, dyn_opts = opts.dynamics_on(True) and opts.explore, dof_opts.with_(max_iter=opts.budget(DYN_ITER))
    first = None
    if dyn and start is not None and gamma is None:
        # the dynamics-started design first, against the exact SOF embedding: the SOF-started descent runs
        # only where it can matter (SOF_STARTED_SKIP)
        first = _dynamics_started(system, plant, _embedded(system, start, h_max, d, cond, count), sof, h_max, d, nc,
                                  gamma, dyn_opts, cond, count)
        g = first.extra.get("dynamics_started_gamma")
        if g is not None and first.certified and first.gamma <= SOF_STARTED_SKIP * start.gamma:
            first.extra["sof_started_gamma"] = start.gamma
            first.notes.append(f"the SOF-started descent was not run: the dynamics-started design certified "
                               f"{first.gamma:.6g}, below {SOF_STARTED_SKIP:g} × the SOF's {start.gamma:.6g}; the "
                               f"SOF-started γ is that of its start, the exact SOF embedding")
            dyn = False
    if start is None and warm_F is None:
        r = _design_sof(system, plant, True, h_max, d, gamma, dof_opts, count)
        r.notes.append("the SOF design gave no certificate to start from; the DOF design started from screened gains")
    elif first is not None and not dyn:
        r = first
    else:
        r = _design_sof(system, plant, True, h_max, d, gamma, dof_opts, count, warm_F=warm_F, start_cert=start)
    if r is not first:
        if start is not None and (not r.certified or r.gamma > start.gamma):
            _fall_back_to(r, start, gamma)  # never worse than the SOF it started from
        r.extra["sof_started_gamma"] = r.gamma if r.certified else None
    if first is not None and r is not first:
        r = _better_of(r, first)
    elif dyn and (gamma is None or not (r.certified and r.gamma <= gamma)):
        r = _dynamics_started(system, plant, r, sof, h_max, d, nc, gamma, dyn_opts, cond, count)
    r.iterations += sof.iterations
    r.extra["sof_gamma"] = sof.gamma
    r.extra["sof_iterations"] = sof.iterations
    r.gamma_history = list(sof.gamma_history) + list(r.gamma_history)
    if r.collapsed_to_sof:
        r.notes.append("the DOF design collapsed to a static gain (B_c = C_c = 0): dynamics did not help here")
    r.wall_time = time.perf_counter() - t0
    return r



def _sof_stage(system, h_max, d, gamma, opts: DesignOptions, count):
    """(the SOF design a DOF design starts from, the iterations left for the DOF descent): a verified
    SOF certificate at this very (h_max, d) handed in as ``warm_start`` is used as it is; otherwise the
    SOF is designed with half the budget (warm-started from the SOF part of ``warm_start``)."""
    total, warm_start = opts.budget(DEFAULT_MAX_ITER), opts.warm_start
    wc = getattr(warm_start, "certificate", warm_start)
    if isinstance(wc, Certificate) and not wc.is_dof and wc.h_max == h_max and wc.d == d and \
            wc.uses_rate_bound == (d is not None) and verify(system, wc, interior_samples=0).certified:
        sof = DesignResult(True, wc.gamma, h_max, d, wc, int(getattr(warm_start, "iterations", 0) or 0),
                           list(getattr(warm_start, "gamma_history", []) or [wc.gamma]), "certified", 0.0, wc.controller, [],
                           "default", wc.condition, count)  # reused: no SDP solved here
        return sof, total
    warm_sof = _warm_gain(warm_start, False, None)
    if warm_sof is None:
        warm_sof = _sof_part(warm_start, system)
    half = max(total // 2, 1)
    sof = _design_sof_h(system, h_max, d, gamma, opts.with_(max_iter=half), count, warm_sof)
    return sof, total - half



# The SOF-started descent (from the exact SOF embedding) is not run once the dynamics-started design has certified
# γ at most this fraction of the SOF's: that descent stays near its start, in the record at most 1.6 % below it
# (gen:3, 2.62492 → 2.58317; Example 3: 2.31983 → 2.31968; docs/dof-vs-sof.md), where Example 3's dynamics-started γ
# is 0.09 to 0.2 (n_c = 4, 2) and gen:5's 32.4 against 105.5; it was 1.0 s of Example 3's 22.8 s DOF design (n_c =
# 4, load 7) and 6 of its 76 SDPs
SOF_STARTED_SKIP = 0.5


def _embedded(system, start: Certificate, h_max, d, cond, count) -> DesignResult:
    """The exact SOF embedding ``start`` as a DOF result (no iteration): the candidate the dynamics-started design
    runs against when it runs first."""
    return DesignResult(True, start.gamma, h_max, d, start, 0, [start.gamma], "certified", 0.0, start.controller, [],
                        "default", cond, count, collapsed_to_sof=True)


def _better_of(r: DesignResult, first: DesignResult) -> DesignResult:
    """The better of the SOF-started design ``r`` and the dynamics-started ``first`` (run against the embedding
    before ``r``), carrying both records: ``first`` wins only when strictly better."""
    if first.certified and first.extra.get("dynamics_started_gamma") is not None and \
            (not r.certified or first.gamma < r.gamma):
        for k, v in r.extra.items():
            first.extra.setdefault(k, v)
        first.extra["sof_started_gamma"] = r.extra.get("sof_started_gamma")
        first.iterations += r.iterations
        first.log = list(r.log) + list(first.log)
        first.notes = [n for n in r.notes if "collapsed" not in n] + list(first.notes)
        return first
    r.extra.update({k: v for k, v in first.extra.items() if k != "sof_started_gamma"})
    r.notes += first.notes
    r.iterations += first.iterations
    return r


def _fall_back_to(r: DesignResult, start: Certificate, gamma) -> None:
    """Make ``r`` the exact SOF embedding ``start`` (certified unless above the requested γ)."""
    adopt(r, start, gamma)
    r.collapsed_to_sof = True



def _dynamics_started(system, plant, r, sof, h_max, d, nc, gamma, opts: DesignOptions, cond, count):
    """The second DOF design: the norm-optimal controller of order nc (:mod:`._norm_design`, started from
    the SOF design's gain among others), certified by a balanced fixed-controller SDP, then the descent
    from that certificate. Returns the better of it and ``r`` (the SOF-started design), with both γ."""
    statics = [sof.certificate.gain()] if sof.certificate is not None else None
    # the small-gain objective (time-varying delays) from the SOF's certified level: the constant-delay norms'
    # minimiser is a controller no any-rate certificate covers (Example 3, n_c = 4)
    level = sof.gamma if sof.certified and sof.gamma is not None and math.isfinite(sof.gamma) else None
    if d is not None and d < 1:
        # a rate bound d < 1: the certificate (Theorem 2) uses it, the small-gain test (any rate) cannot, and the
        # constant-delay norms are the closer objective (Example 1: γ 0.100655 against 0.100817 for the SOF; from the
        # small-gain objective's controller, constant-delay norm 44.2, no certificate)
        level = None
    kw = {"static_gains": statics, "small_gain": level}
    nd = _norm_design(system, h_max, nc, opts, kw)
    if not (nd.levels and not nd.small_gain_proved):
        return _from_norm_design(system, plant, r, h_max, d, nc, gamma, opts, cond, count, nd=nd)
    # the small-gain test proved nothing, not even the SOF's level (Example 2: 1.982 above 1.976; Example 1's
    # matched high-gain loop, whose h_max·ẋ channel is huge): a conservative proxy then, and the constant-delay
    # norms (the floor of any certificate) are the objective (Example 2, n_c = 2: γ 1.96020 against 1.96133)
    r.notes.append(f"dynamics-started design: the small-gain objective ended at {nd.levels[0][1]:.4g}, above its "
                   f"level {level:.4g} (it proved nothing); the constant-delay norms were minimised too")
    sg, nd = nd, _norm_design(system, h_max, nc, opts, dict(kw, small_gain=None))
    # both controllers are certified at h_max first (2 SDPs each where they certify), each certified one descended
    # from, the better kept (own:1, n_c = 1: the small-gain one's, 2.0365 → 1.9788; the constant-delay one's failed);
    # the continuations in h_max (own:3, n_c = 2: 5 failed steps, 139 s) run only where neither certified there
    out = _from_norm_design(system, plant, r, h_max, d, nc, gamma, opts, cond, count, nd=sg, in_h=False)
    kept = {k: out.extra.get(k) for k in ("norm_design", "dynamics_started_gamma")}
    out = _from_norm_design(system, plant, out, h_max, d, nc, gamma, opts, cond, count, nd=nd, in_h=False)
    g_sg, g_cd = kept["dynamics_started_gamma"], out.extra.get("dynamics_started_gamma")
    if g_sg is not None or g_cd is not None:
        if g_sg is not None and (g_cd is None or g_sg <= g_cd):  # the record is of the better one, as ``out`` is
            out.extra.update(kept)
        return out
    # neither: the small-gain controller's continuation first, the constant-delay one's only where it gave nothing
    # better than the SOF-started design (gen:5, n_c = 3: neither certified at h_max; the constant-delay controller,
    # norm 10.25, certified at none of h_max/2 … /32, 25 SDPs; the small-gain one's continuation gave 42.85)
    first = _from_norm_design(system, plant, out, h_max, d, nc, gamma, opts, cond, count, nd=sg, at_h_max=False)
    if first is not out:  # it won (a certificate at h_max below the SOF-started design's)
        return first
    kept = {k: out.extra.get(k) for k in ("norm_design", "dynamics_started_gamma", "h_continuation")}
    out = _from_norm_design(system, plant, out, h_max, d, nc, gamma, opts, cond, count, nd=nd, at_h_max=False)
    if out.extra.get("dynamics_started_gamma") is None and kept["dynamics_started_gamma"] is not None:
        out.extra.update({k: v for k, v in kept.items() if v is not None})  # the record of the one that certified
    return out


def _norm_design(system, h_max, nc, opts: DesignOptions, nd_kw):
    from ._norm_design import norm_design

    return norm_design(system, h_max, nc, seed=opts.seed, progress=opts.progress, **nd_kw)


def _structured_dynamics_started(system, plant, r, h_max, d, nc, gamma, opts: DesignOptions, count):
    """The dynamics-started design of a structured DOF controller (PI, PID, Masked, Decentralized with local
    dynamics): the norm design in θ of F̄(θ) (:func:`._norm_design.norm_design` with ``structure``), started
    from the structured descent's controller ``r`` among the structured screen's gains, certified in the
    controller's own coordinates, then the descent in θ from that certificate. Returns the better of it and
    ``r``, with both γ (``screen_started_gamma``, ``dynamics_started_gamma``)."""
    cond = condition_name(True, d is not None)
    r.extra["screen_started_gamma"] = r.gamma if r.certified else None
    starts = [r.certificate.gain()] if r.certificate is not None else []
    # the constant-delay norms, not the small-gain objective of the unstructured path: a PID's derivative makes the
    # small-gain test (the delay channel h·ẋ) far more conservative than its certificate (example:pid-input-delay:
    # 29.9 at the descent's certified PID, γ = 1.23, against 11.9 near the open loop), so its minimiser there was a
    # controller of norm 10.05; the descent's controller is a start of the constant-delay objective
    return _from_norm_design(system, plant, r, h_max, d, nc, gamma, opts, cond, count,
                             {"static_gains": (), "starts": starts, "structure": opts.structure})


def _from_norm_design(system, plant, r, h_max, d, nc, gamma, opts: DesignOptions, cond, count, nd_kw=None, nd=None,
                      at_h_max=True, in_h=True):
    """The norm design (keywords ``nd_kw``, or its result ``nd``), its controller certified (at h_max unless
    ``at_h_max`` is False; else continued in h_max, unless ``in_h`` is False), the descent from that certificate;
    the better of it and ``r``."""
    from ._norm_design import certify_controller

    st = opts.structure
    if nd is None:
        nd = _norm_design(system, h_max, nc, opts, nd_kw)
    r.extra["norm_design"] = {"norm_lower_bound": nd.norm, "origin": nd.origin, "stable": nd.stable,
                              "evaluations": nd.evaluations, "wall_time": nd.wall_time, "margin": nd.margin}
    r.extra["dynamics_started_gamma"] = None
    if not (nd.stable and math.isfinite(nd.norm)) or not _within_bound(nd.controller.Fbar, opts.gain_bound,
                                                                       opts.gain_bound_kind):
        r.notes.append("dynamics-started design: the norm design gave no admissible controller")
        return r
    cert, why = None, []
    if at_h_max:
        cert, _, ns, why = certify_controller(system, nd.controller, h_max, d, cond, lower_bound=nd.norm,
                                              structure=st)
        count += ns
    if cert is None:
        r2 = _continued_in_h(system, nd.controller, h_max, d, nc, cond, opts, count, r.extra, nd.norm) if in_h else None
        if r2 is None:
            r.notes.append("dynamics-started design: the norm-optimal controller (constant-delay norm "
                           f"{nd.norm:.4g}) could not be certified{'' if in_h else ' at h_max'}"
                           + (f": {why[0]}" if why else ""))
            return r
        cert = r2.certificate
    else:
        r2 = _design_sof(system, plant, True, h_max, d, gamma, opts, count, start_cert=cert, stall=DYN_STALL,
                         tol=DYN_TOL)
    g2 = r2.gamma if r2.certified else cert.gamma
    r.extra["dynamics_started_gamma"] = g2
    if g2 >= (r.gamma if r.certified else math.inf):
        return r
    return _dynamics_won(system, r, r2, cert, nd.origin, gamma)



# The stall test of the descent from the norm design's certificate: once γ fell by less than 12 % over the last 5
# accepted steps, the fixed-controller analysis of its point runs; a clearly better P restarts the descent from it,
# otherwise the descent goes on without the test (see _probes._continue_and_polish). That descent gains slowly but
# steadily (Example 3, n_c = 4: 0.6 % a step at iteration 30 without restart); restarted earlier it gains more in the
# same 30 iterations: certified γ with a threshold of 3 % / 12 %: Example 3, n_c = 4, 0.165852 / 0.0933462; n_c = 2,
# 0.198782 / 0.196728; Example 2, n_c = 2, 1.96000 / 1.96000 (the test does not fire there); it costs 4 more SDPs
# (fixed-controller analyses) on Example 3, n_c = 4. 8 % (16–24 iterations) and 15 % (26, n_c = 2) did worse.
DYN_STALL = 0.12
DYN_ITER = 30  # the descent's budget (a default of 60 before the stall test; see _design_dof): 28 already lost on
# Example 2 (1.960011 against 1.960002), 24 on Example 3, n_c = 2 (0.2014 against 0.1967)
# its convergence test's window (RTOL_WINDOW = 2e-4 elsewhere): that descent is the last, and still gains there
# (Example 2, n_c = 2: 1.4e-5 a step when 2e-4 over 5 steps stopped it at 1.96020)
DYN_TOL = 2e-5

H_STEPS = 6  # steps of the continuation in h_max (see _continued_in_h) ...
H_DESIGNS = 16  # ... and the most designs it runs (a step that does not certify is halved)
STEP_ITER = 10  # descent iterations of an intermediate step (the step at h_max gets the design's budget, 30 at most)
STEP_GROWTH = 1.1  # a step whose certified γ grew by less than this factor doubles the next one



def _continued_in_h(system, controller, h_max, d, nc, cond, opts: DesignOptions, count, extra, norm=None):
    """A continuation in the delay bound, for a norm-optimal controller that does not certify at h_max
    (tuned for constant delays, it may not be for a time-varying one there): certify it at h_max/2,
    h_max/4, … h_max/32, then step the delay bound up to h_max, first in steps of (h_max − h)/H_STEPS.
    At each step the last controller is first certified at the new bound (fixed-controller SDP, with the
    margin-SDP fallback) and a short DOF design (STEP_ITER iterations; the full budget at h_max) descends
    from that certificate (the descent reshapes the controller as the delay grows). The step size
    adapts to the certified margins: a step at which the last controller does not certify is halved, one
    whose γ grew by less than STEP_GROWTH doubles the next (at most H_DESIGNS designs in all). Returns
    the design at h_max, or None; ``extra["h_continuation"]`` records (h_max, γ) of every certified step."""
    from ..types import Controller
    from ._norm_design import certify_controller

    h, cert = _certified_at_a_fraction(system, controller, h_max, d, cond, count, norm, opts.structure)
    if cert is None:
        return None
    warm, step = cert, (h_max - h) / H_STEPS
    steps = [(h, cert.gamma)]
    extra["h_continuation"] = steps
    for _ in range(H_DESIGNS):
        if h >= h_max or step < (h_max - steps[0][0]) / (H_STEPS * 16):
            break
        nxt = min(h + step, h_max)
        last = Controller.coerce(warm.controller, system.m, system.p)
        c, _, ns, _ = certify_controller(system, last, nxt, d, cond, lower_bound=warm.gamma, structure=opts.structure)
        count += ns
        if c is None:
            step /= 2
            continue
        it = min(opts.budget(30), 30) if nxt >= h_max else min(opts.budget(30), STEP_ITER)
        sub = opts.with_(warm_start=c, explore=False, starts=1, dynamics=False, max_iter=it)
        rj = _design_sof(system, augment(system, nc), True, nxt, d, None, sub, SolveCount(), warm_F=c.gain(),
                         tol=DYN_TOL if nxt >= h_max else None)  # the last design, as the descent from a certificate
        count += rj.solves
        grew = c.gamma / max(warm.gamma, 1e-300)
        warm = rj.certificate if rj.certified and rj.gamma < c.gamma else c
        h = nxt
        steps.append((h, warm.gamma))
        if grew < STEP_GROWTH:
            step *= 2
    if h < h_max:
        return None
    out = rj if rj.certified and rj.certificate is warm else adopt(rj, warm)
    out.solves = count  # every SDP of the design, the continuation's included
    return out



def _certified_at_a_fraction(system, controller, h_max, d, cond, count, norm=None, structure=None):
    """(h, certificate) of ``controller`` by the fixed-controller SDP at the first of h = h_max/2, h_max/4,
    … h_max/32 that certifies, or (None, None); its SDPs are added to ``count``."""
    from ._norm_design import certify_controller

    for k in (2, 4, 8, 16, 32):
        cert, _, ns, _ = certify_controller(system, controller, h_max / k, d, cond, lower_bound=norm,
                                            structure=structure)
        count += ns
        if cert is not None:
            return h_max / k, cert
    return None, None



def _dynamics_won(system, r, r2, cert, origin, gamma):
    """``r2`` (the dynamics-started design, from ``cert``) as the result, carrying ``r``'s record."""
    if not r2.certified:  # the descent did not improve on (or lost) its start: keep the start
        adopt(r2, cert)
    r2.collapsed_to_sof = is_collapsed_to_sof(r2.certificate.gain(), system.m, system.p, rtol=1e-7)
    r2.extra = r.extra
    r2.iterations += r.iterations
    r2.start = dict(r2.start or {}, chosen="norm design (" + origin + ")")
    r2.notes = [n for n in r.notes if "collapsed" not in n]
    r2.log = list(r.log) + [dict(e, branch="dynamics-started") for e in r2.log]
    return judge(r2, gamma)
