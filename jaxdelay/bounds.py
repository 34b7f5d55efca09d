"""Lower bounds on any certifiable γ, and where a loop loses stability: properties of the loop itself.

No certificate can be below any of these numbers (each is a property of the closed loop, not of an
LMI), so they show how conservative a certified γ is; every one is labelled a lower bound.

- :func:`lower_bounds`: for a :class:`~jaxdelay.Problem` and a controller, the constant-delay H∞ norms
  at every vertex and delay, the adversarial simulated L2 gain, and the delay at which a vertex loop is
  unstable (if any). A :class:`LowerBounds` record.
- :func:`screen_gain` / :func:`frozen_norm`: the frozen-loop screen of a gain over the polytope and the
  constant delays in [0, h_max] (the sweeps' fixed-gain screen, the designs' lower-bound column): a
  certificate at (h_max, d, γ) covers every frozen loop (constant parameter in the polytope, constant
  delay h ≤ h_max, whose rate 0 ≤ d), so each must be exponentially stable with H∞ norm below γ.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from ._system import System
from .batched import (delay_margin, delay_profile, frozen_loops, hinf_norm, polytope_points, range_rows, spectral_abscissa,
    switching_schedule)
from .types import Controller

ABSCISSA_TOL = 1e-9    # a spectral abscissa of A + A_h above this is taken as proof of instability
GAMMA_RTOL = 1e-8      # γ below lower_bound·(1 − this) is taken as proven infeasible
DEFAULT_DELAYS = 41    # constant delays on [0, max h_max], joined with the grid's own h_max values
DEFAULT_SAMPLES = 8    # interior points of the polytope (besides vertices and edge midpoints)
NORM_DELAYS, NORM_SAMPLES, NORM_EDGE = 21, 16, 3  # frozen_norm's grid: delays, interior samples, points per edge


def delay_grid(h_values, n_delays: int = DEFAULT_DELAYS) -> np.ndarray:
    """Constant delays checked: the grid's h_max values and ``n_delays`` evenly spaced on [0, max]."""
    h = np.asarray(h_values, float)
    return np.unique(np.concatenate([np.linspace(0.0, h.max(), int(n_delays)), h]))


def screen_gain(plant: System, F, h_values, *, n_delays: int = DEFAULT_DELAYS, n_samples: int = DEFAULT_SAMPLES,
                n_edge: int = 1) -> list[dict]:
    """Per h_max of ``h_values``: stability of every frozen loop at every constant delay in
    [0, h_max], and the largest constant-delay H∞ norm (the lower bound on any certified γ).

    Stability comes from the delay margin of each polytope point (that of :func:`jaxdelay.delay_margin`:
    exact in the delay, no delay grid); the norms from one fused call over (polytope points ×
    constant delays, :func:`jaxdelay.batched.hinf_norm_range`), which computes those margins too
    (one compiled function per shape, not two). Returns one dict per h_max with
    ``stable`` (False only where instability is proven), ``lower_bound`` (inf when unstable),
    ``abscissa`` (the spectral abscissa of the proof: 0 for a root on the imaginary axis, the one of
    A + A_h when that is not Hurwitz; None when stable), ``h_worst`` (delay of the bound or of the
    instability) and ``message``.
    """
    import jax.numpy as jnp

    delays = delay_grid(h_values, n_delays)
    alpha = polytope_points(plant.n_vertices, n_samples, n_edge, 0)
    cl = frozen_loops(plant, jnp.asarray(np.asarray(F, float)), jnp.asarray(alpha))
    # the norms (P, H) and the delay margins with their confirmation, by the program the start search's
    # screens run too (range_rows: one compiled program per plant shape)
    g, margin, omega, _, confirmed = (np.asarray(x) for x in range_rows(cl.A, cl.Ah, cl.B, cl.C, cl.D,
                                                                           jnp.asarray(delays)))
    a0 = np.linalg.eigvals(np.asarray(cl.A) + np.asarray(cl.Ah)).real.max(axis=-1)         # h = 0
    where = lambda p: f" at polytope point {np.round(alpha[p], 3).tolist()}" if plant.n_vertices > 1 else ""
    out = []
    for h in h_values:
        row = _instability_row(h, margin, omega, confirmed, a0, where)
        out.append(row if row is not None else _norm_row(h, delays, g))
    return out


def _instability_row(h, margin, omega, confirmed, a0, where):
    """screen_gain's row at h_max = h when instability is proven there (A + A_h not Hurwitz, or a
    Newton-confirmed root on the imaginary axis at a delay ≤ h), else None. ``where(p)`` names polytope point p."""
    proof = np.where(margin == 0, a0 > ABSCISSA_TOL, confirmed & (margin > 0) & (margin <= h * (1 - 1e-9)))
    if not proof.any():
        return None
    p = int(np.argmin(np.where(proof, margin, np.inf)))
    m = float(margin[p])
    msg = (f"unstable at constant delay h → 0 (A + A_h not Hurwitz: spectral abscissa {a0[p]:.3g} > 0)" if m == 0
           else f"unstable at constant delay h = {m:.4g}: a characteristic root crosses the imaginary axis at "
                f"ω = {float(omega[p]):.4g} (delay margin {m:.6g} ≤ h_max)")
    return {"stable": False, "lower_bound": math.inf, "abscissa": float(a0[p]) if m == 0 else 0.0,
            "h_worst": m, "message": msg + where(p)}


def _norm_row(h, delays, g):
    """screen_gain's row at h_max = h of a stable loop: the largest norm ``g`` (polytope points × delays)
    over the delays ≤ h."""
    mask = delays <= h * (1 + 1e-12)
    gg = g[:, mask]
    ok = np.isfinite(gg)          # inf from the first delay that is not below the margin
    if not ok.any():
        return {"stable": True, "lower_bound": 0.0, "abscissa": None, "h_worst": None, "message": ""}
    gm = np.where(ok, gg, -np.inf)
    j = np.unravel_index(np.argmax(gm), gm.shape)
    hw = float(delays[mask][j[1]])
    return {"stable": True, "lower_bound": float(gm[j]), "abscissa": None, "h_worst": hw,
            "message": f"constant-delay H∞ norm {float(gm[j]):.6g} at h = {hw:.4g}"}


def frozen_norm(plant: System, F, h_max: float, *, n_delays: int = NORM_DELAYS, n_samples: int = NORM_SAMPLES,
                n_edge: int = NORM_EDGE) -> float:
    """Largest constant-delay H∞ norm of the loop closed by F over delays in [0, h_max] (inf when
    instability is proven, :func:`screen_gain`): a lower bound on any γ certified for this F.

    The one lower bound of a given gain (the sweep's designed-loop norm, ``reproduce``'s lower-bound
    column, the synthesis bench). Default grid: :data:`NORM_DELAYS` delays, the polytope's vertices,
    :data:`NORM_EDGE` points per edge and :data:`NORM_SAMPLES` interior samples.
    """
    r = screen_gain(plant, F, [h_max], n_delays=n_delays, n_samples=n_samples, n_edge=n_edge)[0]
    return r["lower_bound"]


def unstable_at(plant, F, h_max: float, n: int = 61) -> float | None:
    """The smallest constant delay h ≤ h_max at which a vertex loop has a root in Re s ≥ 0, or None
    when every vertex loop is exponentially stable on all of [0, h_max].

    The smallest vertex delay margin (:func:`jaxdelay.delay_margin`: exact crossing delays, 0 when
    A + A_h is not Hurwitz). Only where that margin is not confirmed (its Newton polish did not
    settle) is the old estimate used instead: the spectral abscissa on ``n`` delays of [0, h_max]."""

    cl = frozen_loops(plant, np.asarray(F, float), np.eye(plant.n_vertices))
    m, _, confirmed = (np.asarray(x) for x in delay_margin(cl.A, cl.Ah, return_details=True))
    if not confirmed.all():
        return _grid_unstable_at(cl, h_max, n)
    k = int(np.argmin(m))
    return float(m[k]) if m[k] <= h_max else None


def _grid_unstable_at(cl, h_max: float, n: int) -> float | None:
    """The first delay of ``linspace(0, h_max, n)`` with a spectral abscissa ≥ 0 at some vertex."""

    hs = np.linspace(0.0, h_max, n)
    a = np.asarray(spectral_abscissa(np.asarray(cl.A)[:, None], np.asarray(cl.Ah)[:, None], hs[None, :]))
    bad = ~(a < 0).all(axis=0)
    return float(hs[np.argmax(bad)]) if bad.any() else None


def loop_lower_bounds(plant, F, h_max: float, d: float | None, *, n_delays: int = 6, sim: bool = True) -> dict:
    """Constant-delay H∞ norms at every vertex and delay, and the adversarial simulated gain.

    Returns a JSON-ready dict: ``hinf`` (list of {vertex, h, norm}), ``hinf_max`` (their largest,
    a lower bound on any certifiable γ), ``simulated_gain`` (power iteration on the loop with the
    parameter switching between the vertices and a sawtooth delay of slope d; None when skipped),
    ``unstable_at_h`` (None when stable at every vertex and constant delay checked).
    """

    h_bad = unstable_at(plant, F, h_max)
    out = {"unstable_at_h": h_bad, "hinf": [], "hinf_max": None, "simulated_gain": None, "is_lower_bound": True}
    if h_bad is not None:
        return out
    hs = np.linspace(0.0, h_max, n_delays)
    cl = frozen_loops(plant, np.asarray(F, float), np.eye(plant.n_vertices))
    ex = lambda M: np.asarray(M)[:, None]
    g = np.asarray(hinf_norm(ex(cl.A), ex(cl.Ah), ex(cl.B), ex(cl.C), ex(cl.D), hs[None, :]))
    out["hinf"] = [{"vertex": i + 1, "h": float(h), "norm": float(g[i, j])} for i in range(g.shape[0]) for j, h in enumerate(hs)]
    out["hinf_max"] = float(np.max(g))
    if sim:
        gs = simulated_lower_bound(plant, F, h_max, d)
        out["simulated_gain"] = gs if math.isfinite(gs) else None
        if not math.isfinite(gs):
            out["simulated_gain_note"] = "simulation not finite at dt = 0.01 (a stiff loop); no simulated bound"
    return out


def simulated_lower_bound(plant, F, h_max, d, T: float = 10.0, dt: float = 0.01, iters: int = 6) -> float:
    """‖z‖/‖w‖ of the worst w found by power iteration (w ← ∇½‖z‖²), the parameter switching
    between the vertices every second and a sawtooth delay of slope d (1 without d): the
    method of :func:`jaxdelay.simulated_gain`, with the step compiled once per plant shape
    and h_max (so repeated CLI calls do not recompile)."""
    import jax.numpy as jnp

    steps = int(round(T / dt))
    h = jnp.asarray(delay_profile("sawtooth", h_max, d, steps, dt))
    vtx = jnp.asarray(switching_schedule(plant.n_vertices, steps, dt, 1.0))
    cl = frozen_loops(plant, np.asarray(F, float), np.eye(plant.n_vertices))
    mats = tuple(jnp.take(M, vtx, axis=-3) if plant.n_vertices > 1 else M[0] for M in cl)
    w = np.random.default_rng(0).normal(size=(steps, plant.q))
    best = 0.0
    for _ in range(iters):
        w = w / math.sqrt(dt * float(np.sum(w * w)))
        g, ez = _power_step(*mats, h, jnp.asarray(w), dt=dt, h_max=float(h_max))
        ez = float(ez)
        if not math.isfinite(ez):
            return math.nan
        best = max(best, math.sqrt(2 * ez))
        w = np.asarray(g)
        if not np.any(w):
            break
    return best


def _power_step(*args, dt, h_max):
    global _POWER
    if _POWER is None:
        import functools

        import jax

        from .batched import simulate

        from ._aot import cached

        @functools.partial(jax.jit, static_argnames=("dt", "h_max"))
        def step(A, Ah, B, C, D, h, w, dt, h_max):
            half_energy = lambda w: 0.5 * simulate(A, Ah, B, C, D, h, w, dt, h_max=h_max, save_x=False).energy_z
            e, g = jax.value_and_grad(half_energy)(w)
            return g, e
        # through the program's export cache (off in the library): a CLI process traced it again every time
        _POWER = cached(step, name="simulated_lower_bound_step")
    return _POWER(*args, dt=dt, h_max=h_max)


_POWER = None


@dataclasses.dataclass(frozen=True)
class LowerBounds:
    """Lower bounds on any γ certifiable for one controller (:func:`lower_bounds`).

    Attributes
    ----------
    unstable_at_h : float or None
        The smallest constant delay ≤ h_max at which a vertex loop is not exponentially stable (then no γ
        can be certified and the norms are not computed); None when stable on [0, h_max].
    hinf : tuple of (vertex, h, norm)
        The constant-delay H∞ norm of each vertex loop at each delay checked.
    hinf_max : float or None
        Their largest: a lower bound on any certifiable γ.
    simulated_gain : float or None
        ‖z‖/‖w‖ of the worst disturbance found by power iteration with the parameter switching between
        the vertices and a varying delay (None when skipped or not finite): a lower bound as well.
    """

    unstable_at_h: float | None
    hinf: tuple
    hinf_max: float | None
    simulated_gain: float | None
    notes: tuple = ()

    @property
    def best(self) -> float | None:
        """The largest of the bounds (None when the loop is unstable or nothing was computed)."""
        vals = [v for v in (self.hinf_max, self.simulated_gain) if v is not None]
        return max(vals) if vals else None

    def to_dict(self) -> dict:
        """The JSON form the CLI prints (``lower_bounds`` key).

        Returns
        -------
        dict
            ``unstable_at_h``, ``is_lower_bound`` (True), ``hinf_max``, ``simulated_gain``, ``hinf`` (one
            ``{"vertex", "h", "norm"}`` each) and, when there are notes, ``simulated_gain_note``.
        """
        out = {"unstable_at_h": self.unstable_at_h, "is_lower_bound": True, "hinf_max": self.hinf_max,
               "simulated_gain": self.simulated_gain,
               "hinf": [{"vertex": v, "h": h, "norm": g} for v, h, g in self.hinf]}
        if self.notes:
            out["simulated_gain_note"] = "; ".join(self.notes)
        return out


def lower_bounds(problem, controller, *, n_delays: int = 6, simulate: bool = True) -> LowerBounds:
    """Lower bounds on any γ certifiable for ``controller`` on ``problem``'s plant and delays.

    Parameters
    ----------
    problem : Problem
        The plant and delay bounds (the condition plays no part: these are properties of the loop).
    controller : Controller, array or mapping
        The controller (an SOF gain, a :class:`~jaxdelay.Controller`, a certificate's controller).
    n_delays : int
        Constant delays on [0, h_max] at which each vertex loop's H∞ norm is computed.
    simulate : bool
        Also the adversarial simulated gain (slower: a power iteration on the delay equation).

    Returns
    -------
    LowerBounds

    Examples
    --------
    >>> import jaxdelay as jd
    >>> pr = jd.Problem(jd.load_system("paper:2"), jd.Static(), jd.DelayBounds(0.5))
    >>> b = jd.lower_bounds(pr, [[-7.1, 0.45]], simulate=False)   # doctest: +SKIP
    >>> b.hinf_max                                                  # doctest: +SKIP
    1.86...
    """

    c = Controller.coerce(controller, problem.system.m, problem.system.p)
    d = loop_lower_bounds(c.plant(problem.system), c.F, problem.h_max, problem.d, n_delays=n_delays, sim=simulate)
    return LowerBounds(d["unstable_at_h"], tuple((r["vertex"], r["h"], r["norm"]) for r in d["hinf"]), d["hinf_max"],
                       d["simulated_gain"], tuple(x for x in (d.get("simulated_gain_note"),) if x))
