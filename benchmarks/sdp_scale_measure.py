"""One fixed-gain analysis SDP at order n, solved by each solver on the same conic data, in this process.

    python benchmarks/sdp_scale_measure.py --n 12 --condition paper --solvers CLARABEL,CVXOPT,SCS

CVXOPT is the package's call (the size rule picks its KKT solver); CVXOPT_CHOL and CVXOPT_KKT force CVXOPT's own
Cholesky KKT solver on a dense G and the structured one (jaxdelay/lmi/_kkt.py). ``--clarabel '{"max_iter": 2}'``
times a few Clarabel iterations (a same-load baseline per iteration where the whole solve takes too long).

Prints one JSON line per solver: seconds, iterations, peak RSS over the start of the solve (a 5 ms sampler),
the objective and whether the exact verifier accepts the point (γ bumped as ``certify_values`` does).
"""
from __future__ import annotations

import argparse
import json
import pathlib
import sys
import time

import numpy as np


def main(argv=None):
    sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))
    import jax
    jax.config.update("jax_enable_x64", True)
    from benchmarks.sections.scale import scale_plant, analysis_data, PeakRSS, verify_point
    from jaxdelay.lmi import _backends

    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, required=True)
    ap.add_argument("--condition", default="paper")
    ap.add_argument("--solvers", default="CLARABEL,CVXOPT,SCS")
    ap.add_argument("--cvxopt", default="{}", help="CVXOPT options (JSON)")
    ap.add_argument("--scs", default="{}", help="SCS keywords (JSON: tighten, options)")
    ap.add_argument("--clarabel", default="{}", help="Clarabel settings (JSON), e.g. {\"max_iter\": 2}")
    a = ap.parse_args(argv)
    plant, F, h, cond = scale_plant(a.n, a.condition)
    t0 = time.perf_counter()
    fg, data = analysis_data(plant, F, h, cond)
    build = time.perf_counter() - t0
    for name in a.solvers.split(","):
        kw = {"CVXOPT": {"options": json.loads(a.cvxopt)}, "SCS": json.loads(a.scs),
              "CLARABEL": {"settings": json.loads(a.clarabel)}}.get(name, {})
        if name in ("CVXOPT_CHOL", "CVXOPT_KKT"):
            fn, kw = _backends.solve_cvxopt, {"options": json.loads(a.cvxopt),
                                              "kkt": "chol" if name == "CVXOPT_CHOL" else "structured"}
        elif name == "CLARABEL_FAER":
            fn, kw = _backends.solve_clarabel, {"settings": {"direct_solve_method": "faer"}}
        else:
            fn = {"CLARABEL": _backends.solve_clarabel, "CVXOPT": _backends.solve_cvxopt,
                  "SCS": _backends.solve_scs}[name]
        with PeakRSS() as mem:
            t0 = time.perf_counter()
            raw = fn(data, **kw)
            wall = time.perf_counter() - t0
        ok, g = verify_point(plant, F, h, cond, fg, raw.x)
        print(json.dumps({"n": a.n, "condition": a.condition, "solver": name, "unknowns": data.A.shape[1],
                          "rows": data.A.shape[0], "cones": [k for kind, k in data.cones if kind == "psd"],
                          "build_s": round(build, 3), "wall_s": round(wall, 3), "solve_s": round(raw.solve_time, 3),
                          "iterations": raw.iterations, "status": raw.status, "peak_MiB": round(mem.peak / 2**20),
                          "per_iteration_s": round(raw.solve_time / raw.iterations, 3) if raw.iterations else None,
                          "gamma_solver": None if raw.objective is None else float(np.sqrt(max(raw.objective, 0))),
                          "verified": ok, "gamma_cert": g}), flush=True)


if __name__ == "__main__":
    main()
