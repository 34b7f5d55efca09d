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

``--phases`` also gives the wall time of the DOF design's parts (the SOF stage, the norm design and, inside it, the
level-set norms of the small-gain objective and the stability checks, the certification of its controller, the
descents, the fixed-controller analyses that end them), each part timed around its function in this process, after a DOF design that warms it up.

Run from the repository root (about a minute; ``--replay`` a minute more)::

    python benchmarks/descent_sdps.py --plant paper:3 --hmax 0.5 --nc 4 --replay --phases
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


def _phases():
    """Wrap the DOF design's parts in timers; returns the dict that receives (seconds, calls) per part."""
    from jaxdelay.synthesis import _dof, _norm_design, _probes

    acc = collections.defaultdict(lambda: [0.0, 0])
    parts = ((_dof, "_sof_stage", "SOF stage"), (_dof, "_norm_design", "norm design"),
             (_norm_design, "hinf_delay_free", "  level-set norms (small-gain objective)"),
             (_norm_design._Objective, "stable", "  stability checks (41 delays)"),
             (_norm_design._Objective, "fine_norm", "  reported norm (fine grid)"),
             (_norm_design, "certify_controller", "certification of its controller"),
             (_probes, "descend", "descents (step SDPs)"), (_probes, "_finish", "end-point analyses"))
    for mod, name, label in parts:
        fn = getattr(mod, name)

        def timed(*a, _fn=fn, _label=label, **k):
            t0 = time.perf_counter()
            try:
                return _fn(*a, **k)
            finally:
                acc[_label][0] += time.perf_counter() - t0
                acc[_label][1] += 1

        setattr(mod, name, timed)
    return acc, [label for _, _, label in parts]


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
    ap.add_argument("--phases", action="store_true", help="the wall time of the DOF design's parts")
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
    if a.phases:   # warm: the norm design's compilation (or its load from the caches) is not a phase
        design(s, a.hmax, a.d, controller="dof", nc=a.nc)
    rec = _record(_backends)
    acc, order = _phases() if a.phases else (None, [])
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
    for label in order:
        secs, calls = acc[label]
        print(f"{label:44} {secs:6.2f} s  {calls:5} calls  {100 * secs / t_dof:4.0f} %")
    if a.replay:
        cvx = [(data, raw) for name, data, raw, _ in rec if name == "CVXOPT" and raw.objective is not None]
        variants = {"as set": None, "refinement 0": {"refinement": 0}}
        for name, (secs, its, dobj) in _replay(_backends, cvx, variants).items():
            print(f"replay {name:13}: {len(cvx)} SDPs {secs:.2f} s, {its:.0f} iterations, "
                  f"objective change ≤ {dobj:.2g} (relative)")


if __name__ == "__main__":
    main()
