"""Bench section ``dof_speed`` (issue 29): the DOF design against the SOF design of the same plant, in one process.

Each row designs the default SOF controller and the default DOF controller of order ``nc`` (the dynamics-started
design included) of one of the paper's examples in this process. ``jax s`` is the DOF design's wall time, ``loop s``
the SOF design's (so ``loop/jax`` is SOF / DOF), and ``time_ratio`` (in the note) DOF / SOF: the goal of issue 29
on Example 3, nc = 4, is ≤ 10. Both γ are certified: each certificate is checked once more by the exact verifier
(:func:`jaxdelay.verify`) here, and a γ it does not accept is printed as such. The note gives both γ, the SDP
counts, whether the DOF result collapsed to a static gain (B_c = C_c = 0), the norm design's evaluations and
seconds and its constant-delay lower bound (not certified).

How it is timed. Both designs are warmed up first (one run each: their JAX compilation, or its load from the
caches; ``compile s`` is the first DOF run less the median of the timed ones); on the rows after the first only
the SOF design is, and their one DOF run includes its compilation (the note says so). Then ``PAIRS`` rounds (one on
the rows after the first), each an SOF design, the DOF design and an SOF design again, so that every DOF run has an SOF
run on either side: the machine's throughput moves by up to 2× from one second to the next on an idle host
(a fixed loop of 16 × 16 eigenvalue problems: 0.50 to 0.98 s over twelve runs), and a single pair of runs gave
ratios from 7.2 to 12.3 (issue 29's closing notes). The ratio of a round is its DOF time over the mean of its two
SOF times; ``time_ratio`` is the median over the rounds, and the note gives every round's ratio. ``jax s`` and
``loop s`` are the medians of the DOF and SOF runs. The designs are deterministic: every round's γ is the same,
and a round that differs is reported. The host's own variation is measured beside them: a fixed NumPy workload
(:func:`_host_probe`, the same eigenvalue problems every time) is timed before every design, and the note gives the
spread of those times (``host_spread``, slowest over fastest): a spread well above 1 says that the machine, not
the designs, moved the round ratios.

``--quick``: Example 3 (Corollary 2, h_max 0.5, nc = 4) only. The full run adds Example 3 at nc = 2, Example 2
(h_max 0.57, nc = 2) and Example 1 (h_max 1.35, d 0.5, nc = 2); ``sizes`` is ignored.
"""
from __future__ import annotations

import statistics
import time

TITLE = "DOF vs SOF design (issue 29): wall-time ratio in one process, certified γ, SDP counts, collapsed or not"

#: (plant, h_max, d, nc) of the rows; the first is the quick run's
CASES = (("paper:3", 0.5, None, 4), ("paper:3", 0.5, None, 2), ("paper:2", 0.57, None, 2), ("paper:1", 1.35, 0.5, 2))
PAIRS = 5  # timed rounds (SOF, DOF, SOF) of the first row; the other rows get one


def _checked(system, r) -> str:
    """γ of ``r`` when the exact verifier accepts its certificate, else what it is."""
    from jaxdelay import verify

    if not r.certified or r.certificate is None:
        return "not certified"
    return f"{r.gamma:.6g}" if verify(system, r.certificate).certified else f"{r.gamma:.6g} (verifier refused)"


def _host_probe() -> float:
    """Seconds of a fixed workload (2000 eigenvalue problems of one 16 × 16 matrix), a gauge of the
    host's speed at this moment (0.1–0.2 s on this project's machine)."""
    import numpy as np

    M = np.random.default_rng(0).standard_normal((16, 16))
    t0 = time.perf_counter()
    for _ in range(2000):
        np.linalg.eigvals(M)
    return time.perf_counter() - t0


def _timed(fn, host=None):
    if host is not None:
        host.append(_host_probe())
    t0 = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t0


def run(sizes, quick):
    from jaxdelay._system import load_system
    from jaxdelay.synthesis import design

    for row, (name, h, d, nc) in enumerate(CASES[:1] if quick else CASES):
        s = load_system(name)
        sof = lambda: design(s, h, d, controller="sof")  # noqa: E731
        dof = lambda: design(s, h, d, controller="dof", nc=nc)  # noqa: E731
        sof()  # the warm-ups: the JAX compilation of each design, or its load from the caches
        # the DOF warm-up on the first row only: the other rows' single DOF run includes its compilation
        t_first = _timed(dof)[1] if row == 0 else None
        rounds = PAIRS if row == 0 else 1
        host = []
        rs, t_prev = _timed(sof, host)
        t_sof, t_dof, ratios, gammas = [t_prev], [], [], set()
        for _ in range(rounds):
            rd, td = _timed(dof, host)
            rs2, t_next = _timed(sof, host)
            t_dof.append(td)
            t_sof.append(t_next)
            ratios.append(td / (0.5 * (t_prev + t_next)))
            gammas.add((rd.gamma, rs2.gamma))
            t_prev = t_next
        t_d, t_s, ratio = statistics.median(t_dof), statistics.median(t_sof), statistics.median(ratios)
        nd = rd.extra.get("norm_design") or {}
        same = "" if len(gammas) == 1 else f"; the rounds' γ differ: {sorted(gammas)}"
        note = (f"{name} h_max {h}{'' if d is None else f' d {d}'} nc {nc}: DOF γ {_checked(s, rd)} "
                f"({rd.solves.sdp} SDPs, {'collapsed to a static gain' if rd.collapsed_to_sof else 'dynamic'}), "
                f"SOF γ {_checked(s, rs)} ({rs.solves.sdp} SDPs); time DOF/SOF {ratio:.1f}× (median of "
                f"{len(ratios)} rounds: {', '.join(f'{x:.1f}' for x in ratios)}; DOF {t_d:.1f} s, SOF {t_s:.2f} s; "
                f"host gauge {min(host):.3f}–{max(host):.3f} s, spread {max(host) / min(host):.2f}"
                f"{'' if t_first is not None else '; DOF not warmed up: its compilation is included'}){same}; "
                f"norm design {nd.get('evaluations', 0)} evaluations, {nd.get('wall_time', 0.0):.1f} s, "
                f"constant-delay norm {nd.get('norm_lower_bound', float('nan')):.4g} (lower bound, not certified)")
        yield {"function": f"design dof {name} nc {nc}", "size": s.n + nc, "jax_s": t_d, "loop_s": t_s,
               "compile_s": None if t_first is None else t_first - t_d,
               "numpy_s": None, "time_ratio": ratio, "round_ratios": ratios, "dof_s": t_dof, "sof_s": t_sof,
               "host_s": host, "host_spread": max(host) / min(host),
               "dof_gamma": rd.gamma if rd.certified else None,
               "sof_gamma": rs.gamma if rs.certified else None, "dof_sdp": rd.solves.sdp, "sof_sdp": rs.solves.sdp,
               "collapsed": bool(rd.collapsed_to_sof), "norm_evaluations": nd.get("evaluations"),
               "norm_design_s": nd.get("wall_time"), "note": note}
