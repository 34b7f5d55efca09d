"""Screening a sweep grid with the batched JAX functions before any SDP is spent.

Only necessary conditions are used, so every ``infeasible`` they give is a proof:

* fixed gain: a certificate at (h_max, d, γ) covers every frozen loop (constant parameter in the
  polytope, constant delay h ≤ h_max, whose rate 0 ≤ d), so each such loop must be exponentially
  stable and its H∞ norm must be below γ. The grid of constant delays and polytope points is
  finite, so the largest norm found is a lower bound on any certified γ.
* synthesis: no frozen loop is known before the design. What holds for *every* controller is the
  feedthrough: the closed-loop transfer tends to D = D_zw + D_u D_c D_yw as ω → ∞, and Ω < 0
  forces γ > σ_max(D) at every vertex, so γ ≤ min over D_c of max_i σ_max(D_i) is impossible.
"""
from __future__ import annotations

import math

import numpy as np

from .._system import System

ABSCISSA_TOL = 1e-9    # a spectral abscissa above this is taken as proof of instability
GAMMA_RTOL = 1e-8      # γ below lower_bound·(1 − this) is taken as proven infeasible
DEFAULT_DELAYS = 41    # constant delays on [0, max h_max], joined with the grid's own h_max values
DEFAULT_SAMPLES = 8    # interior points of the polytope (besides vertices and edge midpoints)


def delay_grid(h_values, n_delays: int = DEFAULT_DELAYS) -> np.ndarray:
    """Constant delays checked: the grid's h_max values and ``n_delays`` evenly spaced on [0, max]."""
    h = np.asarray(h_values, float)
    return np.unique(np.concatenate([np.linspace(0.0, h.max(), int(n_delays)), h]))


def screen_gain(plant: System, F, h_values, *, n_delays: int = DEFAULT_DELAYS, n_samples: int = DEFAULT_SAMPLES) -> list[dict]:
    """Per h_max of ``h_values``: stability of every frozen loop with delay ≤ h_max, and the
    largest constant-delay H∞ norm (the lower bound on any certified γ).

    One batched call over (polytope points × constant delays). Returns one dict per h_max with
    ``stable`` (False only where instability is proven), ``lower_bound`` (inf when unstable),
    ``abscissa`` (largest found), ``h_worst`` (delay where the bound or the instability was found)
    and ``message``.
    """
    import jax.numpy as jnp
    from ..batched import frozen_loops, hinf_norm, polytope_points

    delays = delay_grid(h_values, n_delays)
    alpha = polytope_points(plant.n_vertices, n_samples, 1, 0)
    cl = frozen_loops(plant, jnp.asarray(np.asarray(F, float)), jnp.asarray(alpha))
    ex = lambda M: M[..., None, :, :]
    g, a, _ = hinf_norm(ex(cl.A), ex(cl.Ah), ex(cl.B), ex(cl.C), ex(cl.D), jnp.asarray(delays), return_details=True)
    g, a = np.asarray(g), np.asarray(a)          # (P, H)
    a = np.where(np.isnan(a), -np.inf, a)         # undefined is no proof of anything
    if (a > ABSCISSA_TOL).any():
        # instability is claimed only from roots whose Newton polish converged (a root of the
        # characteristic equation to machine precision, not a collocation artefact)
        from ..batched import rightmost_roots
        s, ok = rightmost_roots(ex(cl.A), ex(cl.Ah), jnp.asarray(delays), num=4, return_status=True)
        re = np.where(np.asarray(ok), np.asarray(s).real, -np.inf).max(axis=-1)
        a = np.where(a > ABSCISSA_TOL, np.minimum(a, np.where(re > ABSCISSA_TOL, re, 0.0)), a)
    out = []
    for h in h_values:
        mask = delays <= h * (1 + 1e-12)
        aa, gg = a[:, mask], g[:, mask]
        amax = float(aa.max())
        if amax > ABSCISSA_TOL:
            j = np.unravel_index(np.argmax(aa), aa.shape)
            hw = float(delays[mask][j[1]])
            out.append({"stable": False, "lower_bound": math.inf, "abscissa": amax, "h_worst": hw,
                        "message": f"unstable at constant delay h = {hw:.4g} (spectral abscissa {amax:.3g} > 0)"
                                   + (f" at polytope point {np.round(alpha[j[0]], 3).tolist()}" if plant.n_vertices > 1 else "")})
            continue
        ok = (aa < -ABSCISSA_TOL) & np.isfinite(gg)
        if not ok.any():
            out.append({"stable": True, "lower_bound": 0.0, "abscissa": amax, "h_worst": None, "message": ""})
            continue
        gm = np.where(ok, gg, -np.inf)
        j = np.unravel_index(np.argmax(gm), gm.shape)
        hw = float(delays[mask][j[1]])
        out.append({"stable": True, "lower_bound": float(gm[j]), "abscissa": amax, "h_worst": hw,
                    "message": f"constant-delay H∞ norm {float(gm[j]):.6g} at h = {hw:.4g}"})
    return out


def frozen_norm(plant: System, F, h_max: float, *, n_delays: int = 11, n_samples: int = DEFAULT_SAMPLES) -> float:
    """Largest constant-delay H∞ norm of the loop closed by F over delays in [0, h_max] (inf if
    unstable): a lower bound on any γ certified for this F."""
    r = screen_gain(plant, F, [h_max], n_delays=n_delays, n_samples=n_samples)[0]
    return r["lower_bound"]


def feedthrough_bound(system: System) -> tuple[float, str]:
    """min over D_c of max_i σ_max(D_zw,i + D_u,i D_c D_yw,i): no controller reaches γ at or below it.

    Closed form when D_u D_c D_yw vanishes (D_u = 0 or D_yw = 0); otherwise a small convex problem,
    whose optimum is lowered by a safety margin so that solver tolerance cannot overstate it.
    """
    Dzw, Du, Dyw = (np.asarray(getattr(system, k), float) for k in ("Dzw", "Du", "Dyw"))
    if not np.any(Du) or not np.any(Dyw):
        val = max(float(np.linalg.norm(M, 2)) if M.size else 0.0 for M in Dzw)
        return val, f"every controller leaves the feedthrough D_zw (σ_max {val:.6g}, the H∞ norm as ω → ∞)"
    import cvxpy as cp
    X = cp.Variable((Du.shape[2], Dyw.shape[1]))
    t = cp.Variable()
    cons = [cp.sigma_max(Dzw[i] + Du[i] @ X @ Dyw[i]) <= t for i in range(Dzw.shape[0])]
    prob = cp.Problem(cp.Minimize(t), cons)
    try:
        prob.solve(solver="CLARABEL")
    except Exception:  # no bound is still an honest answer
        return 0.0, ""
    if prob.status != "optimal" or t.value is None:
        return 0.0, ""
    val = max(0.0, float(t.value) * (1 - 1e-5) - 1e-8)
    return val, f"every controller's feedthrough D_zw + D_u D_c D_yw has σ_max ≥ {val:.6g} (the H∞ norm as ω → ∞)"
