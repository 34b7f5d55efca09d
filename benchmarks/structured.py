"""Structured designs beside unstructured ones (issue 25): decentralized, masked and PI controllers.

For each plant, the unstructured design (Static, or Dynamic for PI) and the structured ones of the same run
(same h_max, d, budget, seed); every γ printed is certified (the exact verifier accepted the certificate,
and the structured controller keeps its structure: ``verify`` checks the declared ``structure``). The ratio
is γ_structured / γ_unstructured, with γ_unstructured the better of the unstructured design run cold and the
unstructured design started from the structured certificate (a structured gain is an unstructured one, so
the ratio is ≥ 1 by construction; the cold run alone may end in a worse local optimum).

Plants: the built-in ``example:two-subsystems`` (n = 4, m = p = 2), the own-plant set ``own:1..4``
(n = 3–5, one input, one output: PI against SOF), and generated two-input plants (open-loop unstable
vertices, two measurements of n states, n up to 6; drawn here with a fixed seed).

Run: ``python benchmarks/structured.py [--max-iter 10] [--quick]``.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # this checkout's jaxdelay, not an installed one


def generated(seed: int, n: int, nv: int = 2):
    """A plant with two inputs and two measured outputs of n states: A = V Λ V⁻¹ with one or two unstable
    modes, perturbed per vertex; small A_h; z = (x₁, u)."""
    import jaxdelay as jd

    rng = np.random.default_rng(seed)
    n_uns = 1 if n < 5 else 2
    lam = np.concatenate([0.2 + 0.6 * rng.random(n_uns), -0.5 - 2.5 * rng.random(n - n_uns)])
    V = rng.standard_normal((n, n)) + 2 * np.eye(n)
    A0 = V @ np.diag(lam) @ np.linalg.inv(V)
    verts = [{"A": A0 + 0.1 * np.linalg.norm(A0, 2) * rng.standard_normal((n, n)) / np.sqrt(n),
              "Ah": 0.2 * rng.standard_normal((n, n)) / np.sqrt(n)} for _ in range(nv)]
    common = {"Bu": rng.standard_normal((n, 2)), "Bw": rng.standard_normal((n, 1)), "Cy": rng.standard_normal((2, n)),
              "Dyw": np.zeros((2, 1)), "Cz": np.vstack([np.eye(n)[:1], np.zeros((2, n))]),
              "Du": np.vstack([np.zeros((1, 2)), np.eye(2)]), "Dzw": np.zeros((3, 1))}
    return jd.make_system(name=f"gen:{seed}:{n}", vertices=verts, **common)


def run(system, structure, h_max, d, max_iter, warm_start=None):
    """(certified γ or None, certificate or None, wall seconds) of the default descent; the certificate is
    verified here again (and with it its declared structure)."""
    import jaxdelay as jd

    t0 = time.perf_counter()
    r = jd.design(jd.Problem(system, structure, jd.DelayBounds(h_max, d)),
                  method=jd.Descent(max_iter=max_iter, warm_start=warm_start))
    ok = r.certified and jd.verify(system, r.certificate).certified
    return (r.gamma if ok else None), (r.certificate if ok else None), time.perf_counter() - t0


def main(argv=None):
    from jaxdelay._xla import configure_program

    configure_program()  # the program's XLA flags (jaxdelay/_xla.py); must run before JAX loads
    import jax

    jax.config.update("jax_enable_x64", True)
    import jaxdelay as jd

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--max-iter", type=int, default=10)
    ap.add_argument("--quick", action="store_true", help="the two-subsystem example and one generated plant only")
    a = ap.parse_args(argv)
    dec = jd.Decentralized([[0], [1]], [[0], [1]])
    cases = [("example:two-subsystems", jd.load_system("example:two-subsystems"), 0.5, None,
              [("static", jd.Static()), ("decentralized", dec), ("masked u2∌y1", jd.Masked([[1, 1], [0, 1]]))])]
    for seed, n in ((1, 3), (2, 4), (3, 6)) if not a.quick else ((2, 4),):
        cases.append((f"generated n={n} seed={seed}", generated(seed, n), 0.3, None,
                      [("static", jd.Static()), ("decentralized", dec)]))
    if not a.quick:
        for k in (1, 2, 3, 4):
            cases.append((f"own:{k}", jd.load_system(f"own:{k}"), 1.0, 0.3 if k in (2, 4) else None,
                          [("dynamic nc=1", jd.Dynamic(1)), ("PI", jd.PI())]))
    print("| plant | n | h_max | d | structure | certified γ | γ / best unstructured | wall s |")
    print("|---|---|---|---|---|---|---|---|")
    for name, system, h, d, structs in cases:
        rows = []
        for label, st in structs:
            g, cert, wall = run(system, st, h, d, a.max_iter)
            rows.append([label, g, wall])
            if label != structs[0][0] and cert is not None:
                # the unstructured design of the same run, started from this structured certificate (a structured
                # gain is an unstructured one): the unstructured γ reported is the better of the cold and warm runs
                g2, _, w2 = run(system, structs[0][1], h, d, a.max_iter, warm_start=cert)
                rows.append([f"{structs[0][0]} from {label}", g2, w2])
        unstructured = lambda lab: lab == structs[0][0] or lab.startswith(structs[0][0] + " from")  # noqa: E731
        free = [g for lab, g, _ in rows if g is not None and unstructured(lab)]
        best = min(free) if free else None
        for label, g, wall in rows:
            structured = not unstructured(label)
            ratio = f"{g / best:.4f}" if structured and g is not None and best is not None else "—"
            gs = "not certified" if g is None else f"{g:.6g}"
            print(f"| {name} | {system.n} | {h:g} | {'any' if d is None else d} | {label} | {gs} | {ratio} | "
                  f"{wall:.1f} |", flush=True)

if __name__ == "__main__":
    main()
