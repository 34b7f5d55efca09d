"""The scale bench's default SOF design at order n, timed by phase, in this process (no Clarabel baseline).

    python benchmarks/design_scale_profile.py --n 16 [--profile out.prof]

The design of the ``design SOF paper (default)`` row of ``jaxdelay bench --section scale`` (the section's plant,
h_max = 0.3, ``Descent()``, after the untimed loading of the screens' programs, with the program's XLA flags): one
line per accepted descent iteration (seconds since the design's start, γ, phase), then one JSON line (wall,
certified γ, iterations, SDPs, stop, the starts) and, per phase, the seconds of the stages that matter at large n
(the start screen, the starts' and ray search's fixed-gain SDPs, the exact verifier, the descent), from ``cProfile``.
"""
from __future__ import annotations

import argparse
import cProfile
import json
import pathlib
import pstats
import sys
import time

STAGES = {"search_start": "start screen (batched JAX)", "_screen": "screen + its starts' SDPs",
          "_ray_search": "ray search", "_descend_starts": "probes, descent, polish", "verify": "exact verifier",
          "solve_cvxopt": "CVXOPT", "_poor": "poor-design check"}


def main(argv=None):
    sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))
    from jaxdelay._xla import configure_program

    configure_program()  # the program's XLA flags, as `jaxdelay bench` has them (jaxdelay/_xla.py); before JAX loads
    import jax
    jax.config.update("jax_enable_x64", True)
    import jaxdelay as jd
    from benchmarks.sections.scale import _design_problem
    from jaxdelay.batched import warm_gain_search

    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, required=True)
    ap.add_argument("--profile", default=None, help="write the cProfile statistics here")
    args = ap.parse_args(argv)
    plant, h_max, problem = _design_problem(args.n)
    warm_gain_search(plant, h_max)
    t0 = time.perf_counter()

    def progress(e):
        print(f"{time.perf_counter() - t0:8.1f} s  it {e['iteration']:3d}  γ {e['gamma']:.6f}  {e.get('phase')}",
              flush=True)

    prof = cProfile.Profile()
    prof.enable()
    r = jd.design(problem, method=jd.Descent(progress=progress))
    prof.disable()
    wall = time.perf_counter() - t0
    print(json.dumps({"n": args.n, "wall_s": round(wall, 1), "certified": r.certified,
                      "gamma": r.gamma if r.certified else None, "iterations": r.iterations,
                      "sdps": getattr(r.solves, "sdp", None), "stop": str((r.convergence or {}).get("stop")),
                      "start": {k: str(v) for k, v in (r.start or {}).items()}}))
    if args.profile:
        prof.dump_stats(args.profile)
    stats = pstats.Stats(prof).stats
    for (_, _, name), (_, calls, _, cum, _) in sorted(stats.items(), key=lambda kv: -kv[1][3]):
        if name in STAGES:
            print(f"  {STAGES[name]:28s} {calls:4d} calls {cum:8.1f} s")


if __name__ == "__main__":
    main()
