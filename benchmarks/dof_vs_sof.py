"""DOF against SOF on generated plants (issue 29): is the default dynamic design ever worse, and how often better?

For each plant and order n_c the default design of a :class:`jaxdelay.Dynamic` structure runs once; its
record holds the SOF design of the same run (``sof_gamma``), the SOF-started DOF design
(``sof_started_gamma``) and the dynamics-started one (``dynamics_started_gamma``). A row:

    plant, n, vertices, p, n_c, SOF γ, DOF γ, strictly better (DOF < SOF·(1 − 1e-6)), never worse
    (DOF ≤ SOF·(1 + 1e-9)), collapsed to a static gain, the constant-delay H∞ norm floor of the DOF
    controller found (a lower bound on any γ certifiable for it), wall time, SDPs.

Every γ printed is certified (exact verifier) or printed as ``none``; the floor is a lower bound.
The plants are the own set (``jaxdelay/data/own``, tools/make_own_plants.py: open-loop unstable
vertices, 1 measured output of n = 3–5, 2–3 vertices; the generator found no 6-state draw), at the
(h_max, d) of ``cases.toml``; any other spec (``paper:3``, a TOML file) runs at ``--hmax``/``--d``.

Run from the repository root (minutes per plant and order; ``--quick`` halves the descent budgets)::

    python benchmarks/dof_vs_sof.py --plants own:1 own:3 --nc 1 2 --out dof_vs_sof.json
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def _row(name, system, h_max, d, nc, max_iter):
    import jaxdelay as jd
    from jaxdelay.bounds import frozen_norm

    problem = jd.Problem(system, jd.Dynamic(nc), jd.DelayBounds(h_max=h_max, d=d))
    t0 = time.perf_counter()
    r = jd.design(problem, method=jd.Descent(max_iter=max_iter))
    wall = time.perf_counter() - t0
    sof = r.extra.get("sof_gamma")
    dof = r.gamma if r.certified else None
    floor = float("nan")
    if r.certified:
        floor = float(frozen_norm(r.certificate.plant(system), r.certificate.gain(), h_max))
    better = dof is not None and sof is not None and dof < sof * (1 - 1e-6)
    never_worse = sof is None or (dof is not None and dof <= sof * (1 + 1e-9))
    return {"plant": name, "n": system.n, "vertices": system.n_vertices, "p": system.p, "nc": nc, "h_max": h_max,
            "d": d, "sof_gamma": sof, "sof_started_gamma": r.extra.get("sof_started_gamma"),
            "dynamics_started_gamma": r.extra.get("dynamics_started_gamma"), "dof_gamma": dof,
            "strictly_better": better, "never_worse": never_worse, "collapsed": bool(r.collapsed_to_sof),
            "norm_floor": floor, "wall_s": wall, "sdps": r.sdp_solves}


def _fmt(x):
    return "none" if x is None else (f"{x:.5g}" if isinstance(x, float) and math.isfinite(x) else str(x))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--plants", nargs="*", default=None, help="system specs (default: every own:K)")
    ap.add_argument("--nc", nargs="*", type=int, default=None, help="orders (default: 1..n)")
    ap.add_argument("--hmax", type=float, default=0.5, help="h_max of a plant not in the own set")
    ap.add_argument("--d", type=float, default=None, help="d of a plant not in the own set")
    ap.add_argument("--quick", action="store_true", help="descent budget 20 iterations instead of 60")
    ap.add_argument("--out", default=None, help="write the rows as JSON here")
    a = ap.parse_args(argv)

    import jax
    jax.config.update("jax_enable_x64", True)
    import jaxdelay as jd
    from benchmarks.sections.synthesis import own_cases

    cases = {name: (h, d) for name, h, d in own_cases()}
    names = a.plants or list(cases)
    rows = []
    for name in names:
        system = jd.load_system(name)
        h_max, d = cases.get(name, (a.hmax, a.d))
        for nc in a.nc or range(1, system.n + 1):
            row = _row(name, system, h_max, d, nc, 20 if a.quick else None)
            rows.append(row)
            print(" | ".join(f"{k} {_fmt(row[k])}" for k in ("plant", "nc", "sof_gamma", "dof_gamma", "strictly_better",
                                                               "never_worse", "collapsed", "norm_floor", "wall_s",
                                                               "sdps")), flush=True)
            if a.out:
                Path(a.out).write_text(json.dumps(rows, indent=1))
    n_better = sum(r["strictly_better"] for r in rows)
    n_worse = sum(not r["never_worse"] for r in rows)
    print(f"\n{len(rows)} designs: DOF strictly better than SOF on {n_better}, worse on {n_worse}")
    return 1 if n_worse else 0


if __name__ == "__main__":
    raise SystemExit(main())
