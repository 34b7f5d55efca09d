"""DOF against SOF on generated plants (issue 29): is the default dynamic design ever worse, and how often better?

For each plant and order n_c the default design of a :class:`jaxdelay.Dynamic` structure runs once; its
record holds the SOF design of the same run (``sof_gamma``), the SOF-started DOF design
(``sof_started_gamma``) and the dynamics-started one (``dynamics_started_gamma``). A row:

    plant, n, vertices, p, n_c, SOF γ, DOF γ, strictly better (DOF < SOF·(1 − 1e-6)), never worse
    (DOF ≤ SOF·(1 + 1e-9)), collapsed to a static gain, the constant-delay H∞ norm floor of the DOF
    controller found (a lower bound on any γ certifiable for it), wall time, SDPs.

Every γ printed is certified (exact verifier) or printed as ``none``; the floor is a lower bound.
The default plants are the generated set ``gen:1`` … ``gen:6`` (``benchmarks/dof_plants``,
tools/make_dof_plants.py: n = 2–6, 1–3 vertices, every vertex open-loop unstable, p < n measured outputs,
one input), at the (h_max, d) of its ``cases.toml``; ``own:K`` (``jaxdelay/data/own``, tools/make_own_plants.py:
n = 3–5, 2–3 vertices, one measured output) runs at that set's (h_max, d); any other spec (``paper:3``, a TOML
file) at ``--hmax``/``--d``. ``--pairs gen:5:1 gen:6:3`` runs chosen (plant, n_c) pairs only.

Run from the repository root (a minute to several per plant and order; ``--quick``: descent budget 20)::

    python benchmarks/dof_vs_sof.py --plants gen:1 gen:3 --nc 1 2 --out dof_vs_sof.json
    python benchmarks/dof_vs_sof.py --markdown dof_vs_sof.json     # the table of finished runs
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
PLANTS = ROOT / "benchmarks" / "dof_plants"


def generated_cases():
    """{name: (h_max, d)} of the generated set (benchmarks/dof_plants/cases.toml)."""
    import tomllib
    data = tomllib.loads((PLANTS / "cases.toml").read_text())
    return {f"gen:{k[3:]}": (float(v["h_max"]), v.get("d")) for k, v in sorted(data.items())}


def load(name):
    """A generated plant (``gen:K``) or any :func:`jaxdelay.load_system` spec."""
    import jaxdelay as jd
    if name.startswith("gen:"):
        return jd.load_system(str(PLANTS / f"gen{name[4:]}.toml"))
    return jd.load_system(name)


def _floor(system, r, h_max):
    """The constant-delay H∞ norm floor of a certified DOF result's loop (a lower bound on any γ certifiable
    for that controller); a collapsed result's is its static gain's (the decoupled controller states only
    stiffen the root finder)."""
    from jaxdelay.bounds import frozen_norm
    F = r.certificate.gain()
    if r.collapsed_to_sof:
        return float(frozen_norm(system, F[: system.m, : system.p], h_max))
    return float(frozen_norm(r.certificate.plant(system), F, h_max))


def _row(name, system, h_max, d, nc, max_iter):
    import jaxdelay as jd

    problem = jd.Problem(system, jd.Dynamic(nc), jd.DelayBounds(h_max=h_max, d=d))
    t0 = time.perf_counter()
    r = jd.design(problem, method=jd.Descent(max_iter=max_iter))
    wall = time.perf_counter() - t0
    sof = r.extra.get("sof_gamma")
    dof = r.gamma if r.certified else None
    floor = _floor(system, r, h_max) if r.certified else float("nan")
    better = dof is not None and (sof is None or dof < sof * (1 - 1e-6))
    never_worse = sof is None or (dof is not None and dof <= sof * (1 + 1e-9))
    return {"plant": name, "n": system.n, "vertices": system.n_vertices, "p": system.p, "nc": nc, "h_max": h_max,
            "d": d, "sof_gamma": sof, "sof_started_gamma": r.extra.get("sof_started_gamma"),
            "dynamics_started_gamma": r.extra.get("dynamics_started_gamma"), "dof_gamma": dof,
            "strictly_better": better, "never_worse": never_worse, "collapsed": bool(r.collapsed_to_sof),
            "norm_floor": floor, "wall_s": wall, "sdps": r.sdp_solves}


def _fmt(x, digits=6):
    if x is None:
        return "none"
    if isinstance(x, bool):
        return "yes" if x else "no"
    return f"{x:.{digits}g}" if isinstance(x, float) and math.isfinite(x) else str(x)


def summary(rows) -> str:
    """The closing line: designs, on how many DOF is strictly better than SOF, on how many worse."""
    n_better = sum(r["strictly_better"] for r in rows)
    n_dyn = sum(r["strictly_better"] and not r["collapsed"] for r in rows)
    n_worse = sum(not r["never_worse"] for r in rows)
    plants = sorted({r["plant"] for r in rows})
    better_plants = sorted({r["plant"] for r in rows if r["strictly_better"]})
    dyn_plants = sorted({r["plant"] for r in rows if r["strictly_better"] and not r["collapsed"]})
    return (f"{len(rows)} designs on {len(plants)} plants: DOF strictly better than SOF in {n_better} designs "
            f"(on {len(better_plants)} of {len(plants)} plants), {n_dyn} of them with a dynamic controller (on "
            f"{len(dyn_plants)} plants; the others a better static gain, B_c = C_c = 0); worse in {n_worse}")


def _gain(r) -> str:
    """1 − DOF/SOF (above 0: DOF better), ``DOF only`` where the SOF certified nothing."""
    if r["dof_gamma"] is None or r["sof_gamma"] is None:
        return "DOF only" if r["dof_gamma"] is not None else "none"
    return f"{1 - r['dof_gamma'] / r['sof_gamma']:.2e}"


def markdown(rows) -> str:
    """The rows as a Markdown table (every γ certified or ``none``; the floor a lower bound)."""
    head = ("plant", "n", "vertices", "p", "h_max", "d", "n_c", "SOF γ", "DOF γ", "SOF-started γ",
            "dynamics-started γ", "1 − DOF/SOF", "collapsed", "floor of the DOF loop", "DOF γ / floor", "s", "SDPs")
    out = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        ratio = (r["dof_gamma"] / r["norm_floor"] if r["dof_gamma"] is not None and math.isfinite(r["norm_floor"])
                 and r["norm_floor"] > 0 else None)
        cells = (r["plant"], r["n"], r["vertices"], r["p"], _fmt(r["h_max"]), _fmt(r["d"]), r["nc"],
                 _fmt(r["sof_gamma"]), _fmt(r["dof_gamma"]), _fmt(r["sof_started_gamma"]),
                 _fmt(r["dynamics_started_gamma"]), _gain(r), _fmt(r["collapsed"]),
                 _fmt(r["norm_floor"]), _fmt(ratio, 4), f"{r['wall_s']:.0f}", r["sdps"])
        out.append("| " + " | ".join(str(c) for c in cells) + " |")
    return "\n".join(out) + "\n\n" + summary(rows) + "\n"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--plants", nargs="*", default=None, help="system specs (default: every gen:K)")
    ap.add_argument("--nc", nargs="*", type=int, default=None, help="orders (default: 1..n)")
    ap.add_argument("--pairs", nargs="*", default=None, help="PLANT:NC pairs instead of --plants × --nc")
    ap.add_argument("--hmax", type=float, default=0.5, help="h_max of a plant not in the generated or own set")
    ap.add_argument("--d", type=float, default=None, help="d of a plant not in the generated or own set")
    ap.add_argument("--quick", action="store_true", help="descent budget 20 iterations instead of 60")
    ap.add_argument("--out", default=None, help="write the rows as JSON here (after each design)")
    ap.add_argument("--markdown", nargs="+", default=None, metavar="JSON",
                    help="print the table of finished runs (their rows in order) and stop")
    a = ap.parse_args(argv)
    if a.markdown:
        print(markdown([r for f in a.markdown for r in json.loads(Path(f).read_text())]), end="")
        return 0

    import jax
    jax.config.update("jax_enable_x64", True)
    from benchmarks.sections.synthesis import own_cases

    cases = {**{name: (h, d) for name, h, d in own_cases()}, **generated_cases()}
    if a.pairs:
        todo = [(p.rsplit(":", 1)[0], [int(p.rsplit(":", 1)[1])]) for p in a.pairs]
    else:
        todo = [(name, a.nc) for name in (a.plants or list(generated_cases()))]
    rows = []
    for name, ncs in todo:
        system = load(name)
        h_max, d = cases.get(name, (a.hmax, a.d))
        for nc in ncs or range(1, system.n + 1):
            row = _row(name, system, h_max, d, nc, 20 if a.quick else None)
            rows.append(row)
            print(" | ".join(f"{k} {_fmt(row[k])}" for k in ("plant", "nc", "sof_gamma", "dof_gamma", "strictly_better",
                                                               "never_worse", "collapsed", "norm_floor", "wall_s",
                                                               "sdps")), flush=True)
            if a.out:
                Path(a.out).write_text(json.dumps(rows, indent=1))
    print("\n" + summary(rows))
    return 1 if any(not r["never_worse"] for r in rows) else 0


if __name__ == "__main__":
    raise SystemExit(main())
