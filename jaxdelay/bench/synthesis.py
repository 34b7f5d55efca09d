"""Bench section ``synthesis`` (issue 4): each design of the paper's examples, default method vs the
paper's Algorithm 1.

One row per design: ``jax s`` is the wall time of the default method (screen + descent + exact
verification; in a fresh process add the one-off JAX compilation of the screen, cached on disk
afterwards), ``loop s`` the wall time of Algorithm 1 at the paper's γ on the same row (``--quick``
skips it). The note gives the certified γ at the paper's h_max, the paper's γ, the lower bound from
the constant-delay H∞ norm, and the iterations of both methods against the paper's count.
``size`` is the plant order n (of the augmented plant for DOF); ``sizes`` is ignored.
"""
from __future__ import annotations

import time

TITLE = "synthesis (issue 4): default method vs Algorithm 1 on the paper's examples (γ, iterations, time)"


def run(sizes, quick):
    from .._system import augment, load_system
    from ..synthesis import design
    from ..synthesis._reproduce import PAPER_ROWS
    from ..synthesis._start import lower_bound

    rows = []
    todo = [r for r in PAPER_ROWS if r[0] in (2, 3) and r[1] == "sof"] if quick else list(PAPER_ROWS)
    for ex, ctrl, cond, d, nc, pg, ph, pit in todo:
        s = load_system(f"paper:{ex}")
        plant = augment(s, nc) if ctrl == "dof" else s
        t0 = time.perf_counter()
        r = design(s, ph, d, controller=ctrl, nc=nc)
        t_def = time.perf_counter() - t0
        lb = lower_bound(plant, r.certificate.gain(), ph) if r.certified else float("nan")
        t_pap, it_pap, ok_pap = None, None, None
        if not quick:
            t0 = time.perf_counter()
            rp = design(s, ph, d, controller=ctrl, nc=nc, gamma=pg, method="paper", max_iter=min(max(pit, 500), 3000))
            t_pap, it_pap, ok_pap = time.perf_counter() - t0, rp.iterations, rp.certified
        g = f"{r.gamma:.5g}" if r.certified else "not certified"
        note = (f"ex{ex} {ctrl} {cond}: γ {g} at h_max {ph} (paper {pg}, lower bound {lb:.5g}); "
                f"default {r.iterations} it vs paper's {pit}" + ("" if it_pap is None else
                f"; Algorithm 1 here: {it_pap} it, {'certified' if ok_pap else 'not certified'}"))
        rows.append({"function": f"design ex{ex} {ctrl}", "size": plant.n, "jax_s": t_def, "loop_s": t_pap, "numpy_s": None,
                     "gamma": r.gamma, "paper_gamma": pg, "lower_bound": lb, "iterations": r.iterations,
                     "paper_iterations": pit, "algorithm1_iterations": it_pap, "note": note})
    return rows
