"""A small soundness campaign for the split-interval ``bessel-legendre-N`` hierarchy (issue 24).

Random plants of :func:`benchmarks.sections.soundness.random_plant` (1 to 4 states, 1 to 3 vertices, its
stabilising gain), each analysed at a random h_max under ``bessel-legendre-N`` (N cycling 2, 3) in one
of three rate settings (any rate, ḣ ≤ d, d_min ≤ ḣ ≤ d), and stability cases (the
closed loop) pushed to the largest certified h_max by :func:`jaxdelay.max_h` at a large γ.
Every certificate goes through :func:`benchmarks.sections.soundness.check` (the exact verifier, γ against the
constant-delay H∞ norm on [0, h_max] at every vertex, and an adversarial simulation); each certified
h_max is compared with the constant-delay margin of every vertex's closed loop
(:func:`jaxdelay.delay_margin`, an upper bound on any certified h_max; the pushed cases are every third
plant whose margin is finite, bisected to 1 % below a cap of 1.5 × the margin). Clarabel only. Run from the repository root:

    python benchmarks/bl_soundness.py --count 40
    python benchmarks/bl_soundness.py --count 9 --condition free-matrix   # another family, same cases
"""
from __future__ import annotations

import argparse
import pathlib
import sys
import time

import numpy as np


def main(argv=None):
    sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))
    import jax

    jax.config.update("jax_enable_x64", True)
    import jaxdelay
    from jaxdelay._system import closed_loop
    from benchmarks.sections.soundness import check, random_plant
    from jaxdelay.lmi.analysis import analyze

    ap = argparse.ArgumentParser()
    ap.add_argument("--count", type=int, default=40)
    ap.add_argument("--start", type=int, default=0)
    ap.add_argument("--condition", default=None,
                    help="a condition name to use for every plant (default bessel-legendre-N, N cycling 2, 3)")
    a = ap.parse_args(argv)
    print(f"# jaxdelay from {jaxdelay.__file__}")
    tally = {"tried": 0, "certified": 0, "false": 0, "margin_cases": 0, "margin_false": 0, "errors": 0,
             "max_norm_ratio": 0.0, "max_sim_ratio": 0.0, "max_h_over_margin": 0.0}
    t0 = time.perf_counter()
    for i in range(a.start, a.start + a.count):
        rng = np.random.default_rng(50_000 + i)
        system, F, desc = random_plant(i)
        N = 2 + i % 2
        mode = i % 3
        d = None if mode == 0 else float(rng.uniform(0.0, 0.9))
        d_min = -float(rng.uniform(0.0, 1.0)) if mode == 2 else None
        h = float(rng.uniform(0.05, 1.5))
        name = a.condition or f"bessel-legendre-{N}"
        label = f"{name} d={d} d_min={d_min}"
        tally["tried"] += 1
        try:
            r = analyze(system, F, h, d, condition=name, d_min=d_min, chain=["CLARABEL"])
        except Exception as e:  # noqa: BLE001 - a crash is a finding, counted
            tally["errors"] += 1
            print(f"plant {i}: {desc}; {label}: error {e.__class__.__name__}: {e}")
            continue
        margins = []
        for k in range(system.n_vertices):
            cl = closed_loop(system.vertex(k), F)
            margins.append(float(jaxdelay.delay_margin(np.asarray(cl.A), np.asarray(cl.Ah))))
        dm = min(margins)
        if r.certified:
            tally["certified"] += 1
            c = check(system, r.certificate, seed=i)
            bad = c["false"] or r.certificate.h_max > dm
            tally["false"] += bool(bad)
            tally["max_norm_ratio"] = max(tally["max_norm_ratio"], c["norm_ratio"])
            tally["max_sim_ratio"] = max(tally["max_sim_ratio"], c["sim_ratio"])
            print(f"plant {i}: {desc}; {label} h_max {h:.3g}: γ {r.gamma:.5g}, norm/γ {c['norm_ratio']:.4f}, "
                  f"sim/γ {c['sim_ratio']:.4f}, exact {c['exact']}, delay margin {dm:.4g}{' FALSE' if bad else ''}",
                  flush=True)
        else:
            print(f"plant {i}: {desc}; {label} h_max {h:.3g}: not certified", flush=True)
        if i % 3 == 0 and np.isfinite(dm):  # the stability margin: push h_max under the same condition, γ large
            try:
                mh = jaxdelay.max_h(system, F, 1e3, d, h_start=min(0.2, dm / 2), rtol=1e-2, h_cap=1.5 * dm, condition=name,
                                    d_min=d_min, chain=["CLARABEL"])
            except Exception as e:  # noqa: BLE001
                tally["errors"] += 1
                print(f"plant {i}: max_h error {e.__class__.__name__}: {e}")
                continue
            if mh.certified and mh.certificate is not None:
                tally["margin_cases"] += 1
                ratio = mh.certificate.h_max / dm
                tally["max_h_over_margin"] = max(tally["max_h_over_margin"], ratio)
                ok = jaxdelay.verify(system, mh.certificate).certified and ratio <= 1.0
                tally["margin_false"] += not ok
                print(f"plant {i}: max_h {mh.certificate.h_max:.4g} certified vs delay margin {dm:.4g} "
                      f"(ratio {ratio:.4f}){'' if ok else ' FALSE'}", flush=True)
    tally["wall_s"] = round(time.perf_counter() - t0, 1)
    print("summary:", tally)


if __name__ == "__main__":
    main()
