"""Bench section ``dof_speed`` (issue 29): the DOF design against the SOF design of the same plant, in one process.

Each row runs the default SOF design and then the default DOF design of order ``nc`` (the dynamics-started design
included) of one of the paper's examples, one after the other in this process, so the load of the machine weighs on
both alike. ``jax s`` is the DOF design's wall time, ``loop s`` the SOF design's (so ``loop/jax`` is SOF / DOF), and
``time_ratio`` (in the note) DOF / SOF: the goal of issue 29 on Example 3, nc = 4, is ≤ 10. Both γ are
certified: each certificate is checked once more by the exact verifier (:func:`jaxdelay.verify`) here, and a γ it
does not accept is printed as such. The note gives both γ, the SDP counts, whether the DOF result collapsed to a
static gain (B_c = C_c = 0), the norm design's evaluations and seconds and its constant-delay lower bound (not
certified).

``--quick``: Example 3 (Corollary 2, h_max 0.5, nc = 4) only. The full run adds Example 3 at nc = 2, Example 2
(h_max 0.57, nc = 2) and Example 1 (h_max 1.35, d 0.5, nc = 2); ``sizes`` is ignored. The SOF design runs twice,
the first a warm-up (its JAX compilation, or the load from the cache: ``compile s``, first minus second run); the
DOF design runs once, its norm design's compilation for the augmented plant included (as in a user's process).
"""
from __future__ import annotations

import time

TITLE = "DOF vs SOF design (issue 29): wall-time ratio in one process, certified γ, SDP counts, collapsed or not"

#: (plant, h_max, d, nc) of the rows; the first is the quick run's
CASES = (("paper:3", 0.5, None, 4), ("paper:3", 0.5, None, 2), ("paper:2", 0.57, None, 2), ("paper:1", 1.35, 0.5, 2))


def _checked(system, r) -> str:
    """γ of ``r`` when the exact verifier accepts its certificate, else what it is."""
    from jaxdelay import verify

    if not r.certified or r.certificate is None:
        return "not certified"
    return f"{r.gamma:.6g}" if verify(system, r.certificate).certified else f"{r.gamma:.6g} (verifier refused)"


def run(sizes, quick):
    from jaxdelay._system import load_system
    from jaxdelay.synthesis import design

    for name, h, d, nc in CASES[:1] if quick else CASES:
        s = load_system(name)
        t0 = time.perf_counter()
        design(s, h, d, controller="sof")  # the warm-up: the screen's JAX compilation, or its load from the cache
        t_first = time.perf_counter() - t0
        t0 = time.perf_counter()
        rs = design(s, h, d, controller="sof")
        t_sof = time.perf_counter() - t0
        t0 = time.perf_counter()
        rd = design(s, h, d, controller="dof", nc=nc)
        t_dof = time.perf_counter() - t0
        nd = rd.extra.get("norm_design") or {}
        ratio = t_dof / t_sof if t_sof > 0 else None
        note = (f"{name} h_max {h}{'' if d is None else f' d {d}'} nc {nc}: DOF γ {_checked(s, rd)} "
                f"({rd.solves.sdp} SDPs, {'collapsed to a static gain' if rd.collapsed_to_sof else 'dynamic'}), "
                f"SOF γ {_checked(s, rs)} ({rs.solves.sdp} SDPs); time DOF/SOF {ratio:.1f}×; norm design "
                f"{nd.get('evaluations', 0)} evaluations, {nd.get('wall_time', 0.0):.1f} s, "
                f"constant-delay norm {nd.get('norm_lower_bound', float('nan')):.4g} (lower bound, not certified)")
        yield {"function": f"design dof {name} nc {nc}", "size": s.n + nc, "jax_s": t_dof, "loop_s": t_sof,
               "compile_s": t_first - t_sof,
               "numpy_s": None, "time_ratio": ratio, "dof_gamma": rd.gamma if rd.certified else None,
               "sof_gamma": rs.gamma if rs.certified else None, "dof_sdp": rd.solves.sdp, "sof_sdp": rs.solves.sdp,
               "collapsed": bool(rd.collapsed_to_sof), "norm_evaluations": nd.get("evaluations"),
               "norm_design_s": nd.get("wall_time"), "note": note}
