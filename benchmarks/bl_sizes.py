"""Per condition and order: scalar decision variables, LMI block sizes, and solve time at n = 2, 4, 8.

For each condition form (any rate; ḣ ≤ 0.3; −0.3 ≤ ḣ ≤ 0.3) on the random plant of
:func:`benchmarks.sections.analysis.random_plant` (one vertex, q = r = 1 channel, a zero gain), prints the
number of scalar unknowns of the LK matrices, the negative-definite blocks (count × order) and the
positive blocks' orders, and the wall time of one fixed-gain min-γ analysis (``analyze``, Clarabel,
median of ``--reps``, after one untimed warm-up; includes the exact verification of the result).
Run from the repository root:

    python benchmarks/bl_sizes.py [--sizes 2,4,8] [--reps 3] [--conditions wirtinger,free-matrix] [--forms any,one,two]
                                  [--no-solve]

``--reps 0`` times a single run with no warm-up (for the largest rows). ``--no-solve`` prints the sizes only
(no SDP: the unknowns and block orders do not depend on the plant's data).
"""
from __future__ import annotations

import argparse
import pathlib
import sys
import time

import numpy as np

CONDITIONS = ("corollary1", "bessel-legendre-0", "wirtinger", "bessel-legendre-2", "bessel-legendre-3", "free-matrix")
FORMS = (("any", None, None), ("one", 0.3, None), ("two", 0.3, -0.3))


def unknowns(cond, n: int) -> int:
    total = 0
    for v in cond.variables():
        r, c = v.shape(n)
        total += r * (r + 1) // 2 if v.symmetric else r * c
    return total


def main(argv=None):
    sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))
    import jax

    jax.config.update("jax_enable_x64", True)
    from benchmarks.sections.analysis import random_plant
    from jaxdelay.lmi.analysis import analyze
    from jaxdelay.lmi.conditions import NUMPY, get_condition

    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", default="2,4,8")
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--conditions", default=",".join(CONDITIONS))
    ap.add_argument("--forms", default=",".join(f[0] for f in FORMS))
    ap.add_argument("--no-solve", action="store_true", help="sizes only, no SDP")
    a = ap.parse_args(argv)
    forms = [f for f in FORMS if f[0] in a.forms.split(",")]
    print("| condition | form | n | unknowns | negative blocks | positive blocks | analyze s | certified |")
    print("|---|---|---|---|---|---|---|---|")
    for n in (int(x) for x in a.sizes.split(",")):
        s = random_plant(n, n)
        F = np.zeros((1, 2))
        for name in a.conditions.split(","):
            for form, d, d_min in forms:
                if name == "corollary1" and form != "any":
                    name_ = "theorem1" if form == "one" else None
                    if name_ is None:
                        continue
                else:
                    name_ = name
                cond = get_condition(name_, d=d, d_min=d_min)
                v = s.vertex(0)
                coef = cond.coefficients(0.3, d, NUMPY)
                lk = {x.name: np.eye(*x.shape(n)) if x.symmetric else np.zeros(x.shape(n)) for x in cond.variables()}
                neg = cond.negative(v, F, lk, coef, 1.0)
                pos = cond.positive(lk, NUMPY)
                walls, ok = [], None
                for k in range(0 if a.no_solve else max(a.reps, 0) + 1):
                    t0 = time.perf_counter()
                    r = analyze(s, F, 0.3, d, condition=name_, chain=["CLARABEL"], d_min=d_min)
                    if k or a.reps == 0:  # --reps 0: one timed run, no warm-up
                        walls.append(time.perf_counter() - t0)
                    ok = r.certified
                wall = f"{np.median(walls):.3f}" if walls else "not run"
                print(f"| {name_} | {form} | {n} | {unknowns(cond, n)} | {len(neg)} × {neg[0][1].shape[0]} | "
                      f"{', '.join(str(M.shape[0]) for _, M in pos)} | {wall} | {ok if walls else 'not run'} |", flush=True)


if __name__ == "__main__":
    main()
