"""Where the DOF design's SDP time goes (issue 29): every SDP of one default DOF design, by solver, size and
interior-point iterations, and the CVXOPT ones solved again under other ``conelp`` options.

The design runs as in ``jaxdelay bench --section dof_speed``: the SOF design twice (the first a warm-up), then the
DOF design once, whose SDPs are recorded (rows × unknowns of the conic data, the largest PSD cone, iterations,
seconds, status). The summary gives, per (solver, shape), the count, the iterations and the seconds, and the
share of the DOF design's wall time spent in the solvers. ``--replay`` solves the recorded CVXOPT SDPs again,
each variant twice in turn (the load of the machine moves): CVXOPT's options as the package sets them, and
``refinement 0`` (no iterative refinement of the search directions, CVXOPT's default for problems without
second-order and PSD cones). For a variant: its seconds, its iterations and the largest relative change of the
objective against the recorded solve. None of these numbers is a certificate: they are solver timings and
solver objectives (the design's own γ is certified, and printed as the exact verifier judges it).

Run from the repository root (about a minute; ``--replay`` a minute more)::

    python benchmarks/descent_sdps.py --plant paper:3 --hmax 0.5 --nc 4 --replay
"""
from __future__ import annotations

import argparse
import collections
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))


def _record(backends):
    """Wrap the two direct solvers of ``backends``; returns the list that receives (solver, data, raw, seconds)."""
    rec = []
    for name, attr in (("CVXOPT", "solve_cvxopt"), ("CLARABEL", "solve_clarabel")):
        fn = getattr(backends, attr)

        def wrapped(data, options=None, _fn=fn, _name=name):
            t0 = time.perf_counter()
            raw = _fn(data, options)
            rec.append((_name, data, raw, time.perf_counter() - t0))
            return raw

        setattr(backends, attr, wrapped)
    return rec


def _replay(backends, cvx, variants, rounds=2):
    """(seconds, iterations, largest relative objective change) of each variant of options on the CVXOPT SDPs."""
    out = {k: [0.0, 0, 0.0] for k in variants}
    for _ in range(rounds):
        for name, opts in variants.items():
            for data, raw in cvx:
                t0 = time.perf_counter()
                r = backends.solve_cvxopt(data, opts)
                acc = out[name]
                acc[0] += (time.perf_counter() - t0) / rounds
                acc[1] += (r.iterations or 0) / rounds
                if r.objective is None or raw.objective is None:
                    acc[2] = float("inf")
                else:
                    acc[2] = max(acc[2], abs(r.objective - raw.objective) / max(abs(raw.objective), 1e-300))
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--plant", default="paper:3")
    ap.add_argument("--hmax", type=float, default=0.5)
    ap.add_argument("--d", type=float, default=None)
    ap.add_argument("--nc", type=int, default=4)
    ap.add_argument("--replay", action="store_true", help="solve the CVXOPT SDPs again under other options")
    a = ap.parse_args(argv)

    import jax

    jax.config.update("jax_enable_x64", True)
    from jaxdelay import verify
    from jaxdelay._system import load_system
    from jaxdelay.lmi import _backends
    from jaxdelay.synthesis import design

    s = load_system(a.plant)
    design(s, a.hmax, a.d, controller="sof")
    t0 = time.perf_counter()
    design(s, a.hmax, a.d, controller="sof")
    t_sof = time.perf_counter() - t0
    rec = _record(_backends)
    t0 = time.perf_counter()
    r = design(s, a.hmax, a.d, controller="dof", nc=a.nc)
    t_dof = time.perf_counter() - t0
    ok = r.certified and verify(s, r.certificate).certified
    print(f"{a.plant} h_max {a.hmax} nc {a.nc}: DOF γ {r.gamma:.6g} ({'certified' if ok else 'NOT certified'}), "
          f"{t_dof:.1f} s; SOF design {t_sof:.2f} s (second run)")
    groups = collections.defaultdict(lambda: [0, 0, 0.0])
    for name, data, raw, secs in rec:
        psd = max((k for kind, k in data.cones if kind == "psd"), default=0)
        g = groups[(name, data.A.shape, psd)]
        g[0], g[1], g[2] = g[0] + 1, g[1] + (raw.iterations or 0), g[2] + secs
    print(f"{'solver':9} {'rows x unknowns':>16} {'PSD':>4} {'SDPs':>5} {'iters':>6} {'it/SDP':>7} {'s':>7} {'ms/it':>6}")
    for (name, shape, psd), (n, its, secs) in sorted(groups.items(), key=lambda kv: -kv[1][2]):
        print(f"{name:9} {f'{shape[0]} x {shape[1]}':>16} {psd:>4} {n:>5} {its:>6} {its / n:>7.1f} {secs:>7.2f} "
              f"{1e3 * secs / max(its, 1):>6.1f}")
    total = sum(x[3] for x in rec)
    print(f"solvers: {total:.1f} s of the DOF design's {t_dof:.1f} s ({100 * total / t_dof:.0f} %)")
    if a.replay:
        cvx = [(data, raw) for name, data, raw, _ in rec if name == "CVXOPT" and raw.objective is not None]
        variants = {"as set": None, "refinement 0": {"refinement": 0}}
        for name, (secs, its, dobj) in _replay(_backends, cvx, variants).items():
            print(f"replay {name:13}: {len(cvx)} SDPs {secs:.2f} s, {its:.0f} iterations, "
                  f"objective change ≤ {dobj:.2g} (relative)")


if __name__ == "__main__":
    main()
