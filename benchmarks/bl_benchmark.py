"""Delay margins of the classic benchmark under each condition (issue 24's table), every one certified.

A = diag(−2, −0.9), A_h = [[−1, 0], [−1, −1]], no input or output (stability: γ is irrelevant, the
feasibility LMI at γ = 1). For each condition and delay-rate setting, :func:`jaxdelay.max_h` brackets
and bisects h_max (relative width ``--rtol``); the value printed is the largest h_max whose certificate
the exact verifier accepted, re-verified here from its JSON form. Run from the repository root:

    python benchmarks/bl_benchmark.py [--rtol 1e-4] [--conditions wirtinger,bessel-legendre-2] [--rates ...] [--table]

``--table`` prints the results once more at the end as a Markdown table (a row per rate, a column per
condition), as in docs/certificate-conditions.md.

Rates: ``const`` (d = d_min = 0), ``mu=X`` (|ḣ| ≤ X: d = X, d_min = −X), ``one=X`` (ḣ ≤ X, unbounded
below), ``any`` (any rate).
"""
from __future__ import annotations

import argparse
import pathlib
import sys
import time

import numpy as np

A_B = np.array([[-2.0, 0.0], [0.0, -0.9]])
AH_B = np.array([[-1.0, 0.0], [-1.0, -1.0]])
RATES = ("const", "mu=0.1", "mu=0.5", "mu=0.8", "one=0.1", "one=0.5", "one=0.8", "any")


def plant():
    from jaxdelay import make_system

    z = lambda r, c: np.zeros((r, c))
    return make_system(A=A_B, Ah=AH_B, Bw=z(2, 1), Bu=z(2, 1), Cz=z(1, 2), Du=z(1, 1), Dzw=z(1, 1), Cy=z(1, 2),
                       Dyw=z(1, 1))


def rate_args(rate: str):
    """(d, d_min) of a rate label."""
    if rate == "const":
        return 0.0, 0.0
    if rate == "any":
        return None, None
    kind, x = rate.split("=")
    return (float(x), -float(x)) if kind == "mu" else (float(x), None)


def margin(cond: str, rate: str, rtol: float):
    """(certified h_max or None, seconds, exact re-verification of the stored certificate)."""
    import jaxdelay
    from jaxdelay.certificate import from_dict
    from jaxdelay.verification import verify

    s = plant()
    d, d_min = rate_args(rate)
    t0 = time.perf_counter()
    res = jaxdelay.max_h(s, np.zeros((1, 1)), 1.0, d, h_start=1.0, rtol=rtol, condition=cond, chain=["CLARABEL"],
                         d_min=d_min)
    wall = time.perf_counter() - t0
    if res.certificate is None:
        return None, wall, False
    again = verify(s, from_dict(res.certificate.to_dict())).certified
    return res.h_max, wall, again


def main(argv=None):
    # this checkout's package, not an installed one (the script's own folder comes first on sys.path)
    sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))
    import jax

    jax.config.update("jax_enable_x64", True)
    ap = argparse.ArgumentParser()
    ap.add_argument("--rtol", type=float, default=1e-4)
    ap.add_argument("--conditions", default="bessel-legendre-0,wirtinger,bessel-legendre-2,bessel-legendre-3,free-matrix")
    ap.add_argument("--rates", default=",".join(RATES))
    ap.add_argument("--table", action="store_true", help="also print a Markdown table (rates × conditions) at the end")
    a = ap.parse_args(argv)
    import jaxdelay

    print(f"# jaxdelay from {jaxdelay.__file__}")
    print("condition | rate | certified h_max | re-verified | seconds")
    conds, cells = a.conditions.split(","), {}
    for rate in a.rates.split(","):
        for cond in conds:
            h, wall, ok = margin(cond, rate, a.rtol)
            hs = "none" if h is None else f"{h:.4f}"
            # a value whose stored certificate did not re-verify is not printed as certified
            cells[rate, cond] = hs if ok or h is None else f"{hs} (not re-verified)"
            print(f"{cond} | {rate} | {hs} | {ok} | {wall:.1f}", flush=True)
    if a.table:
        print("\n| rate | " + " | ".join(f"`{c}`" for c in conds) + " |")
        print("|---|" + "---|" * len(conds))
        for rate in a.rates.split(","):
            print(f"| {rate} | " + " | ".join(cells[rate, c] for c in conds) + " |")


if __name__ == "__main__":
    main()
