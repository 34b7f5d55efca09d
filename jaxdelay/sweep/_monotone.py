"""Monotone maps by construction: every column's certificate is offered to its neighbours.

In the form of Ω the solvers and the verifier use (see :mod:`jaxdelay.lmi.conditions.paper`),
h_max enters only as −S/h_max² and the rate bound only as −(1 − d)Q, with S, Q ≻ 0. Lowering h_max
(or d, for Theorem 1/2) adds a negative semidefinite term, so a certificate at (h_max, d) is, with
the same matrices, one at every (h_max', d') ≤ (h_max, d). After the first pass of a sweep:

* **downward** (exact, no SDP): each column takes the best certificate of itself and its upper
  neighbours (next h_max; next d for Theorem 1/2), re-verified at its own (h_max, d) and at each γ
  of its column. Done in decreasing grid order, so γ*(h_max, d) becomes non-decreasing in both.
* **across** (new matrices, then a warm start): each neighbour's controller, lower and upper, is
  analysed at the column (one fixed-gain SDP). A lower neighbour's controller is a start the column's
  design may have missed; an upper neighbour's is certified at every smaller (h_max, d), and its own
  analysis here can certify a smaller γ than the same matrices re-stated (the downward move) and than
  the column's own design (Example 1 at h_max 1.2, d 0.5: the design's 0.100157 against 0.100063 for
  the controller designed at a larger h_max). Where an offer certifies a smaller γ it is taken; a lower
  neighbour's then warm-starts a design there (taken when it improves on the analysis). An upper
  neighbour's is not designed from again: it is that neighbour's design already.

The two alternate until no offer improves (at most ``MAX_ROUNDS``), first with the lower neighbours'
controllers only, then with the upper neighbours' too. Offers are built from the grid alone and
applied in grid order, so the result does not depend on how many workers ran them.
"""
from __future__ import annotations

import dataclasses

MAX_ROUNDS = 4
RTOL = 1e-6  # an upward offer (a new design) must lower γ* by more than this (relative) to be taken;
# a downward offer (the same certificate, re-verified) is taken whenever its γ* is lower at all, so the
# map is non-decreasing exactly, not to a tolerance


def make_monotone(spec, store, ex) -> dict:
    """Run the downward/upward offers until nothing improves, then the same with the upper neighbours'
    controllers offered too; returns counts for the summary. Every step only lowers a γ*, so running
    the lower-neighbour pass to its end first keeps each column at or below what that pass alone gives
    (taking an upper offer early changes the path: on Example 1 it left (1.2, 0.5) above it)."""
    stats = {"downward": 0, "upward": 0, "offers": 0, "solves": 0, "rounds": 0}
    tried = set()
    for upper in (False, True):
        if upper and ex is None:
            break
        _rounds(spec, store, ex, stats, tried, upper)
    return stats


def _rounds(spec, store, ex, stats, tried, upper):
    for _ in range(MAX_ROUNDS):
        stats["rounds"] += 1
        stats["downward"] += _downward(spec, store)
        if ex is None:
            return
        offers = _offers(spec, store, tried, upper)
        if not offers:
            return
        stats["offers"] += len(offers)
        up, solves = _upward(spec, store, ex, offers)
        stats["upward"] += up
        stats["solves"] += solves
        if not up:
            return
    stats["downward"] += _downward(spec, store)


def _cert(d):
    from ..certificate import from_dict
    try:
        return None if d is None else from_dict(d)
    except Exception:  # noqa: BLE001 - an unreadable certificate is simply not offered
        return None


def _moved(spec, cert, i_d, i_h):
    """``cert`` re-stated at column (i_d, i_h) (same matrices), or None where that is not a valid move."""
    h, d = float(spec.h_max[i_h]), spec.d[i_d]
    if h > cert.h_max:
        return None
    if cert.Q is not None:
        if d is None or float(d) > float(cert.d or 0.0):
            return None
        return dataclasses.replace(cert, h_max=h, d=float(d))
    return dataclasses.replace(cert, h_max=h)


def _downward(spec, store) -> int:
    """Pull the best certificate of the upper neighbours into each column (decreasing grid order)."""
    from ..verification import verify

    D, H, _ = spec.shape
    cols = store.columns()
    improved = 0
    for i_d in reversed(range(D)):
        for i_h in reversed(range(H)):
            c = cols.get((i_d, i_h))
            if c is None:
                continue
            own = c["gamma_star"]
            ups = [(i_d, i_h + 1)] + ([(i_d + 1, i_h)] if spec.rate_bound else [])
            best = None
            for key in ups:
                u = cols.get(key)
                if u is None or u["gamma_star"] is None or not u.get("certificate"):
                    continue
                if (own is None or u["gamma_star"] < own) and (best is None or u["gamma_star"] < best[0]):
                    best = (u["gamma_star"], u["certificate"], key)
            if best is None:
                continue
            src = _cert(best[1])
            cert = None if src is None else _moved(spec, src, i_d, i_h)
            if cert is None or not verify(spec.system, cert, interior_samples=0).certified:
                continue
            what = (f"certificate from h_max = {spec.h_max[best[2][1]]:g}" +
                    ("" if not spec.rate_bound else f", d = {spec.d[best[2][0]]:g}") + ", re-verified here")
            _replace(spec, store, i_d, i_h, cert, what)
            cols[(i_d, i_h)] = {**c, "gamma_star": cert.gamma, "certificate": cert.to_dict()}
            improved += 1
    return improved


def _replace(spec, store, i_d, i_h, cert, what):
    """Make ``cert`` the column's γ*, and every status of the column consistent with it."""
    from ..verification import verify
    from ._screen import design_norm

    changed = []
    for p in store.points():
        if (p["i_d"], p["i_h"]) != (i_d, i_h) or p["status"] == "infeasible":
            continue
        g = p["gamma"]
        by = "design" if p["decided_by"] == "error" else p["decided_by"]
        if g >= cert.gamma and verify(spec.system, dataclasses.replace(cert, gamma=float(g)), interior_samples=0).certified:
            st, msg = "certified", f"certificate of γ* = {cert.gamma:.6g} ({what}) verified at γ = {g:.6g}"
        else:
            st, msg = "not_certified", f"the smallest γ certified here ({what}) is {cert.gamma:.6g}"
        changed.append({**p, "status": st, "decided_by": by, "message": msg})
    from ._store import design_key
    if store.meta(design_key(i_d, i_h)) is None:      # the design's own, for a resumed chain's warm start
        own = store.columns().get((i_d, i_h), {}).get("certificate")
        if own:
            store.set_meta(design_key(i_d, i_h), own)
    ghinf = design_norm(spec, cert.to_dict(), float(spec.h_max[i_h]))
    store.improve_column(i_d, i_h, cert.gamma, cert.to_dict(), f"γ* from the {what}", changed, gamma_hinf=ghinf)


def _offers(spec, store, tried, upper=True) -> list:
    """(column, neighbour) pairs whose controller was not yet tried at that column, in grid order."""
    D, H, _ = spec.shape
    cols = store.columns()
    out = []
    for i_d in range(D):
        for i_h in range(H):
            c = cols.get((i_d, i_h))
            if c is None:
                continue
            own = _cert(c.get("certificate"))
            near = [(i_d, i_h - 1)] + ([(i_d - 1, i_h)] if spec.rate_bound else [])
            if upper:
                near += [(i_d, i_h + 1)] + ([(i_d + 1, i_h)] if spec.rate_bound else [])
            for key in near:
                b = cols.get(key)
                src = None if b is None else _cert(b.get("certificate"))
                if src is None:
                    continue
                tag = ((i_d, i_h), _gain_key(src))
                if tag in tried or (own is not None and _gain_key(own) == tag[1]):
                    continue
                tried.add(tag)
                out.append(((i_d, i_h), key, src))
    return out


def _gain_key(cert):
    import numpy as np
    return np.asarray(cert.gain(), float).tobytes()


def _upward(spec, store, ex, offers):
    """Analyse each offered controller at its column; where it beats γ*, take it and design warm-started
    from it (the design's certificate where it is better still)."""
    from ..certificate import from_dict
    from ._work import design_column, fixed_gain_column

    run_all = ex.run_all

    cols = store.columns()
    # under the spec's condition (before: always the paper's, so a Wirtinger map's upward offers were
    # judged by the weaker condition)
    res = run_all([(fixed_gain_column, (spec.system, src.controller, spec.h_max[k[1]], spec.d[k[0]], [], spec.solvers,
                                        spec.condition_at(spec.d[k[0]]))) for k, _, src in offers])
    # the best offer per column and direction: a lower neighbour's controller starts a design here (as
    # before the upper offers existed, so that path is kept); an upper neighbour's is taken as analysed
    # (its design at the larger h_max is the warm start already). The column takes the best of all.
    better = {}
    for (k, b, src), r in zip(offers, res):
        g, own, side = r.get("gamma_star"), cols[k]["gamma_star"], "up" if b > k else "down"
        if g is not None and (own is None or g < own * (1 - RTOL)) and ((k, side) not in better
                                                                       or g < better[(k, side)][0]):
            cert = from_dict(r["certificate"])
            if src.extra.get("structure") is not None:  # the analysed controller keeps its declared structure
                cert.extra["structure"] = src.extra["structure"]
            better[(k, side)] = (g, cert, b)
    keys = sorted(k for k, side in better if side == "down")
    des = run_all([(design_column, (spec.system, spec.controller, spec.nc, spec.h_max[k[1]], spec.d[k[0]], [],
                                    better[(k, "down")][1], spec.design_at(spec.d[k[0]]))) for k in keys])
    best = {}
    for (k, side), (g, cert, b) in better.items():
        if k not in best or g < best[k][0]:
            best[k] = (g, cert, f"{_src(spec, b)}, analysed here")
    for k, r in zip(keys, des):
        if r.get("gamma_star") is not None and r["gamma_star"] < best[k][0]:
            b = better[(k, "down")][2]
            best[k] = (r["gamma_star"], from_dict(r["certificate"]), f"design warm-started from the {_src(spec, b)}")
    for k in sorted(best):
        _replace(spec, store, k[0], k[1], best[k][1], best[k][2])
    return len(best), _solver_calls(res) + _solver_calls(des)


def _src(spec, b) -> str:
    return f"controller of h_max = {spec.h_max[b[1]]:g}" + ("" if not spec.rate_bound else f", d = {spec.d[b[0]]:g}")


def _solver_calls(results) -> int:
    """Solver calls the column results report (``sdp_solves``, see :mod:`._work`); a failed one reports none."""
    return sum(int(r.get("sdp_solves") or 0) for r in results)
