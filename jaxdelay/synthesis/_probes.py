"""Descent from several starts: a few iterations each, the best continued to convergence and polished."""
from __future__ import annotations

import math


from ..lmi import DESIGN_CHAIN
from ..lmi.analysis import certify_values, solve_fixed_gain
from ._warm import _ctrl
from ._options import DescentOptions, DesignOptions
from ._default import RTOL_STEP, RTOL_WINDOW, STALL_RTOL, WINDOW, descend

POLISH_ROUNDS = 3      # fixed-gain analyses of the end point that may restart the descent (P re-optimised)
PROBE_ITER = 4         # iterations each start gets before the best one is continued alone


def _descend_starts(system, plant, dof, starts, h_max, d, gamma, max_iter, cond, opts: DesignOptions, count,
                    stall=None, tol=None):
    """Descend from each start for a few iterations (labelled restarts), then continue the best one until
    :func:`._default.converged` or the budget (``max_iter``), and polish: a fixed-gain analysis of the
    end point re-optimises P, Q, R, S for its gain; when that lowers γ the descent restarts from there.

    Returns a dict: cert, history (γ of the chosen start, then every accepted step), iterations,
    solves (``count``, to which every SDP here is added), log, origin, notes, convergence (``stop``,
    ``window_change``, ``last_step``, ``text``). ``stall``: the descents' stall test (see
    :class:`~jaxdelay.synthesis._options.DescentOptions`), None for none; ``tol``: its ``tol`` (None: the default).
    """
    budget = max(int(max_iter), 1)
    steps = DescentOptions.of(opts, gamma_target=gamma, stall=stall, tol=tol)
    out = {"cert": None, "history": [], "iterations": 0, "solves": count, "log": [], "origin": None, "notes": []}
    if not starts:
        out["convergence"] = None
        return out
    best = _probe_starts(plant, starts, h_max, d, budget, steps, out)
    out["origin"] = best["origin"]
    cert, hist, info, g_an = _continue_and_polish(system, plant, dof, best, len(starts), h_max, d, cond, budget, steps,
                                                  out)
    cbest = min([x for x in (cert, best["c0"]) if x is not None], key=lambda x: x.gamma)
    out["cert"] = cbest
    out["history"] = hist + ([cbest.gamma] if cbest.gamma < hist[-1] else [])
    out["convergence"] = _convergence(info, out["iterations"], budget, g_an, cbest.gamma, steps.tol)
    return out



def _tally(out: dict, lg, ns, idx) -> None:
    """Add one descent's iterations, SDP solves and log (tagged with its start) to ``out``."""
    out["solves"] += ns  # SolveCount: in place
    out["iterations"] += len(lg)
    out["log"] += [dict(e, start=idx) for e in lg]



def _probe_starts(plant, starts, h_max, d, budget, steps, out) -> dict:
    """A few descent iterations from each start (all the budget when there is one); the best probe."""
    n, progress = len(starts), steps.progress
    probes = []
    for idx, (c0, origin) in enumerate(starts):
        label = f"start {idx + 1}/{n}" + ("" if n == 1 else f": {origin}")
        if progress and idx:
            progress({"iteration": out["iterations"], "gamma": c0.gamma, "lambda": None,
                      "phase": f"restart from {label} (γ of this start)"})
        its = budget - out["iterations"] if n == 1 else min(PROBE_ITER, max(budget - out["iterations"], 1))
        info = {}
        F, vals, hist, lg, ns = descend(plant, c0.gain(), c0.point.values(), h_max, d,
                                        steps.with_(max_iter=its, it0=out["iterations"], label=label), info)
        _tally(out, lg, ns, idx)
        probes.append({"idx": idx, "c0": c0, "origin": origin, "F": F, "vals": vals, "hist": [c0.gamma] + hist, "info": info})
        if info["stop"] == "target":
            break
    return min(probes, key=lambda p: p["hist"][-1])



def _continue_and_polish(system, plant, dof, best, n, h_max, d, cond, budget, steps, out):
    """Continue the best probe to the budget and polish its end point (see :func:`_descend_starts`).
    Returns (certificate of the last polish or None, γ history, the descent's stop info, γ of the analysis)."""
    progress = steps.progress
    F, vals, hist, info = best["F"], best["vals"], best["hist"], best["info"]
    label = f"descent from start {best['idx'] + 1}/{n}"
    for rnd in range(POLISH_ROUNDS + 1):
        if info["stop"] == "budget" and out["iterations"] < budget and (n > 1 or rnd):
            if progress and (n > 1 and rnd == 0):
                progress({"iteration": out["iterations"], "gamma": hist[-1], "lambda": None, "phase": f"continue {label}"})
            F, vals, h2, lg, ns = descend(plant, F, vals, h_max, d,
                                          steps.with_(max_iter=budget - out["iterations"], it0=out["iterations"], label=label),
                                          info)
            _tally(out, lg, ns, best["idx"])
            hist = hist + h2
        cert, g_an = _finish(system, plant, F, vals, dof, h_max, d, cond, out["solves"])
        better = cert is not None and cert.gamma < hist[-1] * (1 - 10 * RTOL_WINDOW)
        if info.get("stalled") is not None and not better and out["iterations"] < budget and rnd < POLISH_ROUNDS:
            # a stall the analysis does not lift: the descent goes on from its own point, without the stall test
            # (Example 2, n_c = 2: 0.06 % a step at its first stall, 1.9665 there against 1.9612 at the budget)
            steps, info = steps.with_(stall=None), {"stop": "budget"}
            continue
        if not better or info["stop"] == "target" or out["iterations"] >= budget or rnd == POLISH_ROUNDS:
            break
        # the analysis found a clearly better P for this gain: restart the descent from it
        if progress:
            progress({"iteration": out["iterations"], "gamma": cert.gamma, "lambda": None,
                      "phase": "restart from the fixed-gain analysis of the end point"})
        F, vals, hist, info = cert.gain(), cert.point.values(), hist + [cert.gamma], {"stop": "budget"}
    return cert, hist, info, g_an



def _convergence(info, iterations, budget, g_analysis, g_final, tol=None):
    """What stopped the design, in words and numbers (the ``convergence`` field of DesignResult)."""
    stop = info.get("stop", "budget")
    win, last = info.get("window_change", math.inf), info.get("last_step", math.inf)
    pct = lambda x: "n/a" if not math.isfinite(x) else f"{100 * x:.3g} %"
    if stop == "converged" and info.get("stalled") is not None:
        text = (f"stalled: γ fell by {pct(win)} over the last {WINDOW} iterations, less than the stall threshold "
                f"{100 * info['stalled']:g} % (the last step: {pct(last)})")
    elif stop == "converged":
        text = (f"converged: γ fell by {pct(win)} over the last {WINDOW} iterations and by {pct(last)} in the last "
                f"(stationarity measure; thresholds {100 * (RTOL_WINDOW if tol is None else tol):g} % and "
                f"{100 * RTOL_STEP:g} %)")
    elif stop == "target":
        text = "stopped: the requested γ was reached"
    elif stop == "stalled":
        text = (f"stalled: γ fell by {pct(win)} over the last {WINDOW} iterations; at that rate the budget left "
                f"({budget - iterations} iterations) could not lower it by {100 * STALL_RTOL:g} %")
    elif stop == "rejected":
        text = "stalled: four steps in a row were rejected (no decrease found at any trust weight)"
    else:
        text = (f"stopped at budget ({budget} iterations), still improving by {pct(win)} over the last "
                f"{WINDOW} iterations ({pct(last)} in the last)")
    return {"stop": stop, "window_change": win if math.isfinite(win) else None,
            "last_step": last if math.isfinite(last) else None, "iterations": iterations, "budget": budget,
            "gamma_analysis": g_analysis, "gamma": g_final, "text": text}


def _finish(system, plant, F, vals, dof, h_max, d, cond, count):
    """The end point's best verified certificate: its own matrices, or a last fixed-controller analysis.

    The analysis (:func:`jaxdelay.lmi.analysis.solve_fixed_gain`, what ``analyze`` runs) always
    runs, so the design reports the smallest γ certified for its final controller and ``analyze``
    of that gain agrees. Returns (certificate or None, γ of the analysis or None).
    """
    ctrl = _ctrl(system, F, dof)
    cert, _, _ = certify_values(system, ctrl, vals, h_max, d, None, cond, {"method": "default"})
    out = solve_fixed_gain(system, plant, F, ctrl, h_max, d, None, cond, chain=DESIGN_CHAIN)
    count += out.count
    c2 = out.cert
    cands = [x for x in (cert, c2) if x is not None]
    return (min(cands, key=lambda x: x.gamma) if cands else None), (None if c2 is None else c2.gamma)
