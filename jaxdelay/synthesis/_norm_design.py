"""Fixed-order controllers by non-smooth minimisation of the largest constant-delay H∞ norm.

The objective is f(F̄) = max over the vertices α_i and a grid of constant delays h_k ∈ [0, h_max] of
‖G_cl(α_i, h_k)‖∞ for the closed loop of the augmented plant with the static gain
F̄ = [[D_c, C_c], [B_c, A_c]] (a DOF controller of order n_c; n_c = 0 is a static gain). Every
certificate of Theorem 1/2 or Corollary 1/2 covers these frozen loops, so f is a **lower bound** on
any certifiable γ for that controller, and its minimiser is the controller that a certificate can
at best reach. The controller itself is not certified here.

f is a maximum of functions that are smooth where the loops are stable and their peaks unique, so it
is minimised as HIFOO (Burke, Henrion, Lewis and Overton 2006) and TDS-CONTROL (Appeltans and
Michiels 2023) do: BFGS with the weak Wolfe line search of Lewis and Overton (2013, "Nonsmooth
optimization via quasi-Newton methods", Math. Program. 141), which keeps working on non-smooth
maxima, restarted a few times from its end point. The gradient is the one of the active term
(``jax.grad`` of :func:`jaxdelay.hinf_norm`, the envelope theorem). The norm is ``inf`` where a loop
is unstable, so the line search never accepts a destabilising step; accepted points are also checked
on a finer delay grid with :func:`jaxdelay.spectral_abscissa` (a check only, its gradient is not used), every
CHECK_EVERY points and at the end of a run, and not where the small-gain objective below its level proves it.

Two changes of objective serve the dynamics-started DOF design (issue 29), whose controller must then be
certified for *time-varying* delays: a damping floor (every loop shifted by σ, :func:`_shifted`), and
``small_gain``: the norm of the small-gain system of the delay, (w, q) ↦ (z, γ̂·h_max·ẋ) with a
diagonal scaling optimised with the controller (:func:`_small_gain`), instead of the constant-delay
norms, whose minimiser the any-rate certificates need not cover. The small-gain systems are delay-free, so
their norm is computed by the level-set method (:func:`hinf_delay_free`, NumPy, ~1 ms) rather than by the
frequency search of :func:`jaxdelay.hinf_norm` (~20 ms). The reported ``norm`` is always the
constant-delay norm of the controller found (a lower bound).

With a controller structure (:mod:`jaxdelay.structures`: Masked, Decentralized, PI, PID) the variables are θ of
F̄(θ) = F̄₀ + Σ θ_i E_i (:class:`_InTheta`: the objective and its gradient by the chain rule, ∇_θ f = Nᵀ ∇f for
vec F̄ = N θ + f₀), and every start is a gain of the structure (the structured screen's, and the usual starts
projected onto it), so every controller returned is of the structure, its fixed entries exact.
"""
from __future__ import annotations

import dataclasses
import heapq
import math
import time
from functools import partial
from typing import Any, NamedTuple

import numpy as np
import scipy.linalg as sla

from .._system import System, augment, dof_to_Fbar
from ..types import Controller, SolveCount

N_DELAYS = 9          # delays in the objective's grid (endpoints included)
N_CHECK = 41          # delays of the stability check of accepted points
MAX_ITER = 80         # BFGS iterations per run
RESTARTS = 1          # BFGS restarts from the end point (fresh inverse Hessian)
# Local maxima refined per frequency search. hinf_norm's default (3) can be used up by a flat
# stretch of |G| near ω = 0 (each point of it counts as a local maximum), and the optimiser then
# drives the loop into the missed resonance; 8 was enough on the paper's examples.
CANDIDATES = 8
FINE_GRID = 1000      # frequency grid of the reported norm
LQG_WEIGHTS = [(r, s) for r in (1.0, 1e-1, 1e-2, 1e-3) for s in (1.0, 1e-1, 1e-2, 1e-3)]
LQG_KEEP = 2          # observer-based starts kept (lowest initial norm)
DENSE_GRID = 240      # fixed frequency grid (plant scale) merged into every evaluation
# The damping floor: the objective is the norm of the loops shifted by σ = MARGIN × the plant's frequency
# scale (see _shifted), so that its minimiser keeps every root left of −σ. Without it the minimiser of
# Example 3 (n_c = 2) parks a mode at −0.07 ± 5.23j (norm 0.402) that no LK certificate at h_max 0.5 covers.
MARGIN = 0.05
TIE_RTOL = 1e-3  # end values of the small-gain objective this close count as a tie (broken by the constant-delay norm)
SMALL_GAIN_ROUNDS = 4  # runs of the small-gain objective, each at the level the last one reached
CHECK_EVERY = 25  # accepted BFGS points per stability check (a check on N_CHECK delays costs ~7 evaluations;
# Example 2, n_c = 2, checks at every 10th point: ~35 % of its norm design, whose value stays above its level)
SMALL_GAIN_PROOF = 1e-3  # a small-gain value this far (relative) below its level stands for the stability check
# The small-gain objective's starts are probed (PROBE_ITER BFGS iterations each), and the full runs go on from the
# PROBE_KEEP best probes: the four full runs of Example 3 (n_c = 4) were 55 % of its norm design's evaluations
PROBE_ITER = 15
PROBE_KEEP = 2
# The later small-gain rounds run without BFGS restart (each new level is a fresh start of its own): Example 3, n_c = 4,
# 1476 evaluations against 2051 (γ certified after the descent 0.165852 against 0.141054)


@dataclasses.dataclass
class NormDesignResult:
    """A controller of order ``nc`` minimising the largest constant-delay H∞ norm (not certified).

    ``norm`` is the largest H∞ norm over the vertices and ``delays``: a lower bound on any γ a
    certificate can give this controller (and on the worst-case L2 gain of its loop). ``stable``
    says whether every frozen loop on the finer grid ``check_delays`` has spectral abscissa < 0.
    ``starts`` lists (origin, initial norm, final norm) for each start.
    """

    controller: Controller
    norm: float
    nc: int
    h_max: float
    stable: bool
    delays: np.ndarray
    starts: list
    evaluations: int
    wall_time: float
    origin: str
    notes: list = dataclasses.field(default_factory=list)
    margin: float = 0.0
    levels: list = dataclasses.field(default_factory=list)

    @property
    def small_gain_proved(self) -> bool:
        """Whether the small-gain objective ended below its first level γ̂ (by SMALL_GAIN_PROOF, relative): only
        then does its value bound the loop's gain for time-varying delays (:func:`_small_gain`); above it, the
        test proved nothing, not even the level it started from (False for the constant-delay objective)."""
        return bool(self.levels) and self.levels[0][1] < self.levels[0][0] * (1 - SMALL_GAIN_PROOF)

    def to_dict(self) -> dict:
        return {"kind": "norm_design", "grade": "lower bound (not certified)", "norm": self.norm, "nc": self.nc,
                "h_max": self.h_max, "stable": self.stable, "delays": self.delays.tolist(),
                "controller": self.controller.to_dict(), "starts": [list(s) for s in self.starts],
                "evaluations": self.evaluations, "wall_time": self.wall_time, "origin": self.origin,
                "notes": list(self.notes), "margin": self.margin, "levels": [list(v) for v in self.levels]}


class _Grids(NamedTuple):
    """The objective's fixed grids: the polytope's vertices ``alpha``, the delays of the objective and
    of the stability check, and two frequency grids in the plant's scale (``wgrid`` merged into every
    evaluation, ``wfine`` for the reported norm)."""

    alpha: Any
    delays: Any
    check: Any
    wgrid: Any
    wfine: Any


def _shifted(A, Ah, h, margin: float):
    """The loop of x̃ = e^{σt}x (σ = ``margin``): (A + σI, A_h e^{σh}). Its H∞ norm bounds the unshifted one
    from above (maximum modulus on Re s ≥ −σ) and is finite only when every root lies left of −σ."""
    import jax.numpy as jnp

    n = A.shape[-1]
    return A + margin * jnp.eye(n, dtype=A.dtype), Ah * jnp.exp(margin * jnp.asarray(h))[..., None, None]


def _grids(plant: System, h_max: float, n_delays: int, n_check: int) -> _Grids:
    import jax.numpy as jnp

    from ..batched import polytope_points

    alpha = jnp.asarray(polytope_points(plant.n_vertices, 0, 0), jnp.float64)
    delays = jnp.linspace(0.0, float(h_max), int(n_delays), dtype=jnp.float64)
    check = jnp.linspace(0.0, float(h_max), int(n_check), dtype=jnp.float64)
    scale = 1.0 + float(np.abs(np.asarray(plant.A)).max() + np.abs(np.asarray(plant.Ah)).max())
    # the reported norm's sweep in the plant's scale, beside hinf_norm's refined search in the loop's: 125 points a
    # decade (4000 were ~0.4 s of Example 3's norm design, n_c = 4, for the same value, 0.251091)
    wfine = jnp.asarray(np.concatenate([[0.0], scale * np.logspace(-4, 4, FINE_GRID)]))
    wgrid = jnp.asarray(np.concatenate([[0.0], scale * np.logspace(-3, 3, DENSE_GRID)]))
    return _Grids(alpha, delays, check, wgrid, wfine)


def _ex(M):
    return M[..., None, :, :]


def _loops(plant: System, x, a):
    """The frozen closed loops of the gain ``x`` (flattened F̄) at the polytope points ``a``."""
    from ..batched import frozen_loops

    return frozen_loops(plant, x[: plant.m * plant.p].reshape((plant.m, plant.p)), a)


def _small_gain(cl, gh, tau=1.0):
    """The delay-free system of the small-gain test for time-varying delays, ``gh`` = γ̂·h_max.

    With x(t − h(t)) = x(t) − q(t), q = Δẋ, (Δv)(t) = ∫_{t−h(t)}^t v: the loop is
    ẋ = (A + A_h)x − A_h q + B w, and ‖Δ‖ ≤ h_max for every delay 0 ≤ h(t) ≤ h_max, whatever its rate
    (Cauchy–Schwarz). When the system (w, q) ↦ (z, γ̂·h_max·ẋ) has H∞ norm < γ̂, the small-gain theorem
    bounds the L2 gain w → z of the loop by γ̂ for all such delays: a robust-performance measure that, unlike the constant-delay norms,
    sees the time variation the paper's certificates cover. ``tau`` (a scalar or one entry > 0 per
    state) scales the delay channel, q ↦ T⁻¹q and ẋ ↦ Tẋ with T = diag(τ) (Δ acts on every state alike,
    so it commutes with T and the test stays valid): the D-scaling that makes the small-gain test far
    less conservative; it is optimised with the controller."""
    import jax.numpy as jnp

    M = cl.A + cl.Ah
    t = jnp.broadcast_to(jnp.asarray(tau, M.dtype), (M.shape[-1],))
    zq = jnp.zeros(cl.D.shape[:-1] + (M.shape[-1],), M.dtype)
    B = jnp.concatenate([cl.B, -cl.Ah / t[None, :]], axis=-1)
    C = jnp.concatenate([cl.C, gh * t[:, None] * M], axis=-2)
    D = jnp.concatenate([jnp.concatenate([cl.D, zq], axis=-1),
                         jnp.concatenate([gh * t[:, None] * cl.B, -gh * t[:, None] * cl.Ah / t[None, :]], axis=-1)],
                        axis=-2)
    return type(cl)(M, jnp.zeros_like(M), B, C, D)


def _objective_loops(plant: System, x, a, gh, robust: bool):
    """The loops the objective measures: the frozen loops, or (``robust``) their small-gain systems at the
    level ``gh`` = γ̂·h_max with the diagonal scaling τ = exp(x[m·p:]) (the last n entries of x)."""
    import jax.numpy as jnp

    cl = _loops(plant, x, a)
    return _small_gain(cl, gh, jnp.exp(x[plant.m * plant.p:])) if robust else cl


def _each_loop_delay(one, cl, delays):
    """``one(A, Ah, B, C, D, h)`` for every loop of ``cl`` (leading axis) and every delay: (loops, delays, ...)."""
    import jax

    per_delay = jax.vmap(one, in_axes=(None, None, None, None, None, 0))
    return jax.vmap(per_delay, in_axes=(0, 0, 0, 0, 0, None))(cl.A, cl.Ah, cl.B, cl.C, cl.D, delays)


def _dense(g: _Grids, cl, margin):  # noqa: D401
    """The peak over the fixed grid ``wgrid`` in the plant's (not the loop's) frequency scale, and its
    frequency: hinf_norm's grid scales with the loop matrices, so a large controller moves it away
    from the plant's resonances."""
    import jax.numpy as jnp

    from ..batched import sigma_max

    v = _each_loop_delay(lambda A, Ah, B, C, D, h: sigma_max(*_shifted(A, Ah, h, margin), B, C, D, h, g.wgrid),
                         cl, g.delays)
    v = jnp.where(jnp.isfinite(v), v, -1.0)
    return v.max(axis=-1), g.wgrid[jnp.argmax(v, axis=-1)]


def _values(plant: System, g: _Grids, robust: bool, x, margin, gh=0.0):
    """The norm of every (vertex, delay) loop (shifted by the margin) and its peak frequency; inf where
    unstable or NaN."""
    import jax.numpy as jnp

    from ..batched import hinf_norm

    cl = _objective_loops(plant, x, g.alpha, gh, robust)
    L, k = cl.A.shape[0], g.delays.shape[0]
    A, Ah = _shifted(jnp.broadcast_to(_ex(cl.A), (L, k) + cl.A.shape[1:]),
                     jnp.broadcast_to(_ex(cl.Ah), (L, k) + cl.Ah.shape[1:]), g.delays[None, :], margin)
    norm, _, w = hinf_norm(A, Ah, _ex(cl.B), _ex(cl.C), _ex(cl.D), g.delays, candidates=CANDIDATES,
                           return_details=True)
    dv, dw = _dense(g, cl, margin)
    w = jnp.where(dv > norm, dw, w)
    norm = jnp.where(jnp.isfinite(norm), jnp.maximum(norm, dv), norm)
    return jnp.where(jnp.isnan(norm), jnp.inf, norm), w


def _sg_loops(plant: System, g: _Grids, x, gh):
    """The small-gain systems (A, B, C, D) of every vertex (delay-free: their A_h is zero)."""
    cl = _objective_loops(plant, x, g.alpha, gh, True)
    return cl.A, cl.B, cl.C, cl.D


def _smax_at(A, B, C, D, w: float) -> float:
    G = C @ np.linalg.solve(1j * w * np.eye(A.shape[0]) - A, B) + D
    return float(np.linalg.svd(G, compute_uv=False)[0])


def _smax_many(A, B, C, D, ws) -> list:
    """[:func:`_smax_at` at each of ``ws``] in one stacked solve and SVD (the same LAPACK calls per frequency, so
    the same values to the bit; ~2.3 × faster at six frequencies, n = 8, where NumPy's call overhead dominates)."""
    ws = np.asarray(ws, float)
    G = C @ np.linalg.solve(1j * ws[:, None, None] * np.eye(A.shape[0]) - A, B) + D
    return [float(v) for v in np.linalg.svd(G, compute_uv=False)[:, 0]]


def hinf_delay_free(A, B, C, D, rtol: float = 1e-9, max_iter: int = 40):
    """(‖G‖∞, peak frequency) of the delay-free system (A, B, C, D); (inf, NaN) unless A is Hurwitz.

    The level-set method of Boyd and Balakrishnan (1990) and Bruinsma and Steinbuch (1990): from a lower
    bound γ (ω = 0, ∞ and the most lightly damped pole), the frequencies where σ_max(G(jω)) = (1 + 2·rtol)γ
    are the imaginary eigenvalues of a Hamiltonian matrix; σ_max at the midpoints of those intervals is the
    next bound, until none lies above. Quadratic convergence, a few 2n × 2n eigenvalue problems: the
    small-gain objective's norm, on the delay-free systems of :func:`_small_gain`, costs ~1 ms (NumPy) where
    the frequency search of :func:`jaxdelay.hinf_norm` took ~20 ms, and has no grid that can miss a peak.
    The value is σ_max at a frequency, so never above the norm (a lower bound accurate to ``rtol``, unless an
    imaginary eigenvalue is missed by the tolerance on its real part, when it stops at the bound reached).
    ``inf`` as the frequency: the peak is the ω → ∞ limit σ_max(D). Where the arithmetic overflows (the
    line search's far trial points) the answer is (inf, NaN) as for an unstable system.
    """
    try:
        with np.errstate(all="ignore"):
            g, w = _level_set_norm(*(np.asarray(M, float) for M in (A, B, C, D)), rtol, max_iter)
    except (np.linalg.LinAlgError, ValueError):
        return math.inf, math.nan
    return (g, w) if math.isfinite(g) else (math.inf, math.nan)


def _level_set_norm(A, B, C, D, rtol, max_iter):
    lam = np.linalg.eigvals(A)
    if not np.all(np.isfinite(lam)) or lam.real.max() >= 0 or not (np.all(np.isfinite(B)) and np.all(np.isfinite(C))
                                                                   and np.all(np.isfinite(D))):
        return math.inf, math.nan
    damp = np.abs(lam.imag) / np.maximum(np.abs(lam), 1e-300)
    cand = [0.0, float(abs(lam[int(np.argmax(damp))].imag))]
    vals = _smax_many(A, B, C, D, cand)
    if not np.all(np.isfinite(vals)):
        return math.inf, math.nan
    i = int(np.argmax(vals))
    best, wp = vals[i], cand[i]
    sd = float(np.linalg.svd(D, compute_uv=False)[0]) if D.size else 0.0
    if sd > best:
        best, wp = sd, math.inf
    if not best > 0:
        return 0.0, 0.0
    Iq, Ir = np.eye(D.shape[1]), np.eye(D.shape[0])
    n = A.shape[0]
    H = np.empty((2 * n, 2 * n))  # the Hamiltonian [[Ab, B R⁻¹ Bᵀ], [−Cᵀ(I + D R⁻¹ Dᵀ)C, −Abᵀ]]
    for _ in range(max_iter):
        g = (1 + 2 * rtol) * best
        Ri = np.linalg.inv(g * g * Iq - D.T @ D)
        Ab = A + B @ Ri @ D.T @ C
        H[:n, :n], H[:n, n:], H[n:, :n], H[n:, n:] = Ab, B @ Ri @ B.T, -C.T @ (Ir + D @ Ri @ D.T) @ C, -Ab.T
        if not np.all(np.isfinite(H)):
            return math.inf, math.nan
        ev = np.linalg.eigvals(H)
        im = np.sort(ev.imag[(np.abs(ev.real) <= 1e-8 * (1 + np.abs(ev))) & (ev.imag >= 0)])
        if len(im) < 2:
            break
        mids = 0.5 * (im[:-1] + im[1:])
        v = _smax_many(A, B, C, D, mids)
        if not np.all(np.isfinite(v)):
            return math.inf, math.nan
        j = int(np.argmax(v))
        if not v[j] > best:
            break
        best, wp = v[j], float(mids[j])
    return best, wp


def _fine(plant: System, g: _Grids, x):
    """The largest norm on the check delays with the denser frequency search (the reported bound)."""
    import jax.numpy as jnp

    from ..batched import hinf_norm
    from ..batched import sigma_max

    cl = _loops(plant, x, g.alpha)
    norm = hinf_norm(_ex(cl.A), _ex(cl.Ah), _ex(cl.B), _ex(cl.C), _ex(cl.D), g.check, grid=FINE_GRID,
                     candidates=CANDIDATES)
    v = _each_loop_delay(lambda A, Ah, B, C, D, h: sigma_max(A, Ah, B, C, D, h, g.wfine).max(), cl, g.check)
    norm = jnp.where(jnp.isfinite(norm), jnp.maximum(norm, v), norm)
    return jnp.max(jnp.where(jnp.isnan(norm), jnp.inf, norm))


def _active(plant: System, robust: bool, x, a, h, w, margin, gh=0.0):
    """The peak of one (shifted) loop at its (fixed) frequency: the envelope-theorem gradient of the active term."""
    from ..batched import sigma_max

    cl = _objective_loops(plant, x, a[None], gh, robust)
    return sigma_max(*_shifted(cl.A[0], cl.Ah[0], h, margin), cl.B[0], cl.C[0], cl.D[0], h, w[None])[0]


def _abscissa(plant: System, g: _Grids, x):
    """The largest spectral abscissa of the loops over the check delays (inf for NaN)."""
    import jax.numpy as jnp

    from ..batched import spectral_abscissa

    cl = _loops(plant, x, g.alpha)
    a = spectral_abscissa(_ex(cl.A), _ex(cl.Ah), g.check)
    return jnp.max(jnp.where(jnp.isnan(a), jnp.inf, a))


def _all_terms(plant: System, g: _Grids, robust: bool, x, w, margin, gh=0.0):
    """Value and gradient of every (vertex, delay) peak at its frequency, and of ω = 0 (the same for
    every delay) per vertex."""
    import jax
    import jax.numpy as jnp

    alpha, delays = g.alpha, g.delays
    aa = jnp.repeat(alpha, delays.shape[0], axis=0)
    hh = jnp.tile(delays, alpha.shape[0])
    a2 = jnp.concatenate([aa, alpha])
    h2 = jnp.concatenate([hh, jnp.zeros(alpha.shape[0], delays.dtype)])
    w2 = jnp.concatenate([w.reshape(-1), jnp.zeros(alpha.shape[0], w.dtype)])
    vg = jax.vmap(jax.value_and_grad(partial(_active, plant, robust)), in_axes=(None, 0, 0, 0, None, None))
    return vg(x, a2, h2, w2, margin, gh)


# The compiled functions take the plant as its leaves and its tree (static) and the grids as a tuple: exported
# functions (jaxdelay._aot) serialize plain tuples of arrays, not the System and _Grids types.


def _j_values(pl, g, x, margin, gh, robust, tree):
    return _values(tree.unflatten(pl), _Grids(*g), robust, x, margin, gh)


def _j_sg_loops(pl, g, x, gh, tree):
    return _sg_loops(tree.unflatten(pl), _Grids(*g), x, gh)


def _j_fine(pl, g, x, tree):
    return _fine(tree.unflatten(pl), _Grids(*g), x)


def _j_active(pl, x, a, h, w, margin, gh, robust, tree):
    return _active(tree.unflatten(pl), robust, x, a, h, w, margin, gh)


def _j_terms(pl, g, x, w, margin, gh, robust, tree):
    return _all_terms(tree.unflatten(pl), _Grids(*g), robust, x, w, margin, gh)


def _j_abscissa(pl, g, x, tree):
    return _abscissa(tree.unflatten(pl), _Grids(*g), x)


_COMPILED: dict = {}


def _compiled(name: str):
    """The objective's jitted function ``name``, one per process, through the program's export cache
    (:mod:`jaxdelay._aot`, off in the library). The plant and the grids are arguments, not constants closed
    over: one trace per shape, so a second plant of the same sizes (or a second process, from the export
    cache) compiles nothing; closed over, every plant was traced anew (3–4 s of Example 3's norm design)."""
    f = _COMPILED.get(name)
    if f is None:
        import jax

        from .._aot import cached

        static = ("robust", "tree") if name in ("values", "terms", "grad") else ("tree",)
        fn = jax.jit(jax.grad(_j_active, argnums=1) if name == "grad" else globals()["_j_" + name],
                     static_argnames=static)
        f = _COMPILED[name] = cached(fn, name=f"norm_design_{name}")
    return f


class _Objective:
    """f(F̄) and its gradient (jit-compiled once per shape: the plant and the grids are arguments), counting
    evaluations."""

    def __init__(self, plant: System, h_max: float, n_delays: int, n_check: int, margin: float = 0.0,
                 robust: bool = False):
        import jax
        import jax.numpy as jnp

        g = _grids(plant, h_max, n_delays, n_check)
        self.robust = bool(robust)  # the small-gain objective: x = [F̄, log τ] (see _small_gain)
        self.margin = float(margin)  # the shift σ of the objective's loops (see _shifted); changed without a recompile
        self.gh = 0.0  # γ̂·h_max of the small-gain objective (_small_gain); 0: the constant-delay norms
        # the plant as a pytree argument: its name and description are static (part of the trace's key)
        leaves, self._tree = jax.tree_util.tree_flatten(dataclasses.replace(plant, name="", description=""))
        self._plant = tuple(jnp.asarray(v) for v in leaves)  # on the device once, not copied at every call
        self._g, self._bound = tuple(g), {}  # the resolved compiled functions (see _call)
        from ..batched import frozen_loops

        frozen_loops(plant, np.zeros((plant.m, plant.p)), g.alpha[:1])  # its input check, on the concrete plant
        self._w_inf = 1e8 * (1.0 + float(np.abs(np.asarray(g.wgrid)).max()))  # "ω = ∞" where σ_max(D) is the peak
        self.alpha = np.asarray(g.alpha)
        self.delays, self.check = np.asarray(g.delays), np.asarray(g.check)
        self.shape, self.count = (plant.m, plant.p), 0
        self.size, self.n = plant.m * plant.p, plant.n
        self.h_max = float(h_max)

    def _call(self, name: str, *args, **static):
        """The compiled function ``name`` at these arguments, resolved on its first call (see :func:`_compiled`)."""
        # Python floats as float64 arrays: the export cache keeps functions of arrays only
        args = tuple(np.float64(a) if isinstance(a, float) else a for a in args)
        f = self._bound.get(name)
        if f is None:
            f = self._bound[name] = _compiled(name).resolve(*args, **static)
        return f(*args)

    def _values(self, x, margin, gh):
        return self._call("values", self._plant, self._g, x, margin, gh, robust=self.robust, tree=self._tree)

    def _sg_loops(self, x, gh):
        return self._call("sg_loops", self._plant, self._g, x, gh, tree=self._tree)

    def _fine(self, x):
        return self._call("fine", self._plant, self._g, x, tree=self._tree)

    def _grad(self, x, a, h, w, margin, gh):
        return self._call("grad", self._plant, x, a, h, w, margin, gh, robust=self.robust, tree=self._tree)

    def _terms(self, x, w, margin, gh):
        return self._call("terms", self._plant, self._g, x, w, margin, gh, robust=self.robust, tree=self._tree)

    def _abscissa(self, x):
        return self._call("abscissa", self._plant, self._g, x, tree=self._tree)

    def __call__(self, x):
        """(f, ∇f) at x (the gradient of the active vertex and delay); (inf, NaN) where unstable."""
        f, grad = self.lazy(x)
        if not math.isfinite(f):
            return math.inf, np.full(np.shape(x), np.nan)
        g = grad()
        return (f, g) if np.all(np.isfinite(g)) else (math.inf, np.full(np.shape(x), np.nan))

    def lazy(self, x):
        """(f, a function of no argument giving ∇f at x): the gradient only where it is asked for. The line search
        (:func:`_wolfe`) needs none at a trial point that fails the sufficient decrease, ~40 % of the trials of
        Example 3's norm design (n_c = 4; one JAX call each). f is inf where unstable (the function then gives NaN)."""
        self.count += 1
        x = np.asarray(x, float)
        g, w = self._norms(x)
        i, k = np.unravel_index(int(np.argmax(g)), g.shape)
        f = float(g[i, k])
        if not math.isfinite(f):
            return math.inf, lambda: np.full(x.shape, np.nan)
        return f, lambda: np.asarray(self._grad(x, self.alpha[i], self.delays[k], w[i, k], self.margin, self.gh), float)

    def _norms(self, x):
        """The norm of every (vertex, delay) loop and its peak frequency, (loops, delays) each. The small-gain
        objective's systems are delay-free: their norms by :func:`hinf_delay_free` (on the loops shifted by
        the margin), the constant-delay loops' by the frequency search of :func:`_values`."""
        if not self.robust:
            return tuple(np.asarray(v, float) for v in self._values(x, self.margin, self.gh))
        A, B, C, D = (np.asarray(v, float) for v in self._sg_loops(x, self.gh))
        out = [hinf_delay_free(a + self.margin * np.eye(a.shape[0]), b, c, e) for a, b, c, e in zip(A, B, C, D)]
        g = np.array([[v] for v, _ in out], float)
        w = np.array([[self._w_inf if math.isinf(f) else f] for _, f in out], float)
        return np.where(np.isnan(g), np.inf, g), w

    def bundle(self, x, delta: float):
        """Gradients (k, size) of the terms within ``delta`` of the maximum: the peak of each vertex and
        delay, and the ω = 0 value of each vertex (delay-independent, a frequent rival of the peak)."""
        x = np.asarray(x, float)
        g, w = self._norms(x)
        vals, grads = (np.asarray(v, float) for v in self._terms(x, w, self.margin, self.gh))
        self.count += 1
        f = float(g.max())
        keep = np.isfinite(vals) & (vals >= f - delta) & np.all(np.isfinite(grads), axis=1)
        return grads[keep]

    def fine_norm(self, x) -> float:
        """The largest norm on the finer delay grid with a denser frequency search (the reported bound)."""
        return float(self._fine(np.asarray(x, float)))

    def stable(self, x) -> bool:
        """Whether every frozen loop on the check delays has spectral abscissa < 0 (~7 evaluations' cost)."""
        return bool(float(self._abscissa(np.asarray(x, float))) < 0)

    def stable_along(self, x) -> bool:
        """:meth:`stable` for the BFGS runs: the small-gain objective below its level γ̂ (by a margin of
        SMALL_GAIN_PROOF) implies it, so the check is skipped there. The small-gain theorem: a value below
        γ̂ bounds the gain of the delay channel q ↦ h_max·T·ẋ below 1, and ‖Δ‖ ≤ h_max for every delay in
        [0, h_max] (:func:`_small_gain`), so the loop is stable for all of them, constant ones included; the
        value of the shifted loops bounds that of the loops themselves (:func:`_shifted`)."""
        if self.robust and self.gh > 0:
            g, _ = self._norms(x)
            if float(g.max()) < (self.gh / self.h_max) * (1 - SMALL_GAIN_PROOF):
                return True
        return self.stable(x)


class _InTheta:
    """An :class:`_Objective` seen in θ of a structure's F̄(θ) = F̄₀ + Σ θ_i E_i (``x`` = [θ, log τ]).

    The point handed to the objective is [vec F̄(θ), log τ] (row-major vec, as the objective reshapes it);
    gradients are mapped back by the chain rule, ∇_θ = Nᵀ ∇_vec F̄. ``margin`` and ``gh`` are the wrapped
    objective's (set through this object, as :func:`norm_design` does)."""

    def __init__(self, obj: _Objective, structure):
        self.obj, self.structure = obj, structure
        self.N = np.asarray(structure.basis, float).reshape(structure.n_params, -1).T  # (m·p, k)
        self.f0 = np.asarray(structure.F0, float).ravel()
        self.k = structure.n_params

    def __getattr__(self, name):  # robust, delays, check, shape, size, n, count: the objective's
        obj = self.__dict__.get("obj")
        if obj is None:
            raise AttributeError(name)
        return getattr(obj, name)

    def __setattr__(self, name, value):
        if name in ("margin", "gh"):
            setattr(self.obj, name, value)
        else:
            object.__setattr__(self, name, value)

    def lift(self, x):
        """[vec F̄(θ), log τ] of x = [θ, log τ]."""
        x = np.asarray(x, float)
        return np.concatenate([self.N @ x[: self.k] + self.f0, x[self.k:]])

    def _back(self, g):
        g = np.asarray(g, float)
        return np.concatenate([g[..., : self.obj.size] @ self.N, g[..., self.obj.size:]], axis=-1)

    def __call__(self, x):
        f, g = self.obj(self.lift(x))
        return (f, np.full(np.shape(x), np.nan)) if not math.isfinite(f) else (f, self._back(g))

    def lazy(self, x):
        f, grad = self.obj.lazy(self.lift(x))
        return f, lambda: self._back(grad())

    def bundle(self, x, delta: float):
        G = self.obj.bundle(self.lift(x), delta)
        return self._back(G) if len(G) else np.zeros((0, np.size(x)))

    def fine_norm(self, x) -> float:
        return self.obj.fine_norm(self.lift(x))

    def stable(self, x) -> bool:
        return self.obj.stable(self.lift(x))

    def stable_along(self, x) -> bool:
        return self.obj.stable_along(self.lift(x))

    def gain(self, x) -> np.ndarray:
        """F̄(θ) of x (exactly of the structure: its fixed entries are F̄₀'s)."""
        return self.structure.gain(np.asarray(x, float)[: self.k])


def _wolfe(fun, x, f0, g0, d, c1=1e-4, c2=0.9, max_steps=30):
    """Weak Wolfe line search by bracketing and bisection (Lewis and Overton 2013, Sec. 4.2).

    Returns (t, x_new, f_new, g_new) or None. ``inf`` (an unstable loop) counts as a failed
    sufficient decrease, so t shrinks until every frozen loop is stable again.
    """
    s = float(g0 @ d)
    if not s < 0:
        return None
    lazy = getattr(fun, "lazy", None)  # (f, gradient function): no gradient at a trial that fails (see _Objective)
    lo, hi, t = 0.0, math.inf, 1.0
    best = None
    for _ in range(max_steps):
        xt = x + t * d
        if lazy is None:
            ft, gt = fun(xt)
        else:
            ft, grad = lazy(xt)
            if math.isfinite(ft) and not ft > f0 + c1 * t * s:
                gt = grad()
                if not np.all(np.isfinite(gt)):
                    ft = math.inf  # as fun(xt) says: a non-finite gradient counts as an unstable point
        if not math.isfinite(ft) or ft > f0 + c1 * t * s:
            hi = t
        else:
            if best is None or ft < best[2]:
                best = (t, xt, ft, gt)
            if gt @ d < c2 * s:
                lo = t
            else:
                return t, xt, ft, gt
        t = 0.5 * (lo + hi) if math.isfinite(hi) else 2.0 * lo
    return best  # sufficient decrease without the curvature condition: still a descent step


def min_norm_convex(G):
    """The least-norm point of the convex hull of the rows of G (nnls with the simplex constraint as
    a heavily weighted row)."""
    from scipy.optimize import nnls

    k = G.shape[0]
    if k == 1:
        return G[0]
    big = 1e3 * (1.0 + np.abs(G).max())
    M = np.vstack([G.T, big * np.ones((1, k))])
    lam, _ = nnls(M, np.concatenate([np.zeros(G.shape[1]), [big]]))
    lam = lam / max(lam.sum(), 1e-300)
    return lam @ G


def _bundle_step(fun, bundle, x, f):
    """A gradient-sampling step (Burke, Lewis and Overton 2005): minus the least-norm convex
    combination of the near-active gradients, for shrinking nearness δ."""
    for rel in (1e-2, 1e-3, 1e-4):
        G = bundle(x, rel * abs(f))
        if len(G) == 0:
            continue
        gm = min_norm_convex(G)
        if np.linalg.norm(gm) <= 1e-9 * (1 + abs(f)):
            return None  # (near) Clarke stationary
        ls = _wolfe(fun, x, f, gm, -gm / max(np.linalg.norm(gm), 1e-12))
        if ls is not None:
            return ls
    return None


def _first_unstable(stable, points) -> int | None:
    """The index of the first of ``points`` (x, f, g) that ``stable`` rejects, checking the last one first
    (the usual case: every point stable, one check); None when none is rejected."""
    if not points or stable(points[-1][0]):
        return None
    return next((i for i, p in enumerate(points[:-1]) if not stable(p[0])), len(points) - 1)


def bfgs_max(fun, x0, *, max_iter=MAX_ITER, restarts=RESTARTS, stable=None, bundle=None, ftol=1e-6,
             check_every=CHECK_EVERY, defer=False):
    """Non-smooth BFGS on ``fun`` (value, gradient) from x0 with a finite value; returns (x, f).

    Each run starts with H = I scaled to the first gradient; a run ends when the line search finds
    no decrease, or f falls by less than ``ftol`` (relative) over 10 iterations. ``stable`` (x → bool)
    may reject an accepted point: the run then ends at the point before the first rejected one. It is
    asked every ``check_every`` accepted points and at the end of a run (about the cost of seven
    evaluations of the objective each, it dominated the run when asked at every point); where it
    rejects the last point, the earlier ones are asked in order, so the run ends where a check at
    every point would have ended it (unless an unstable point is followed by stable ones only).
    ``bundle`` ((x, δ) → gradients of the terms within δ of the max) gives a gradient-sampling step
    where the BFGS direction fails (at a kink of the max, where BFGS stalls). ``defer`` (one run, ``restarts`` = 0):
    the check at the end of the run is left to the caller, and the return is (x, f, settle), ``settle()`` giving the
    (x, f, ∇f) that the check would have returned (None in place of settle when nothing is left to check). The
    run's values decrease, so the settled f is at least the unsettled one.
    """
    x = np.asarray(x0, float).ravel()
    f, g = fun(x)
    if not math.isfinite(f):
        return (x, math.inf, None) if defer else (x, math.inf)
    every = max(int(check_every), 1)
    for _ in range(restarts + 1):
        H = np.eye(x.size) * min(1.0, 1.0 / max(np.linalg.norm(g), 1e-12))
        hist = [f]
        f_run0 = f
        checked, pending = (x, f, g), []  # the last point known stable, the accepted points since
        for _ in range(max_iter):
            ls = _wolfe(fun, x, f, g, -H @ g)
            if ls is None and bundle is not None:
                ls = _bundle_step(fun, bundle, x, f)
                H = np.eye(x.size) * min(1.0, 1.0 / max(np.linalg.norm(g), 1e-12))
            if ls is None:
                break
            t, xn, fn, gn = ls
            s, y = xn - x, gn - g
            x, f, g = xn, fn, gn
            pending.append((x, f, g))
            if stable is not None and len(pending) >= every:
                bad = _first_unstable(stable, pending)
                if bad is not None:
                    x, f, g = ([checked] + pending)[bad]
                    pending = []
                    break
                checked, pending = pending[-1], []
            hist.append(f)
            sy = float(s @ y)
            if sy > 1e-16 * np.linalg.norm(s) * np.linalg.norm(y):
                rho = 1.0 / sy
                V = np.eye(x.size) - rho * np.outer(s, y)
                H = V @ H @ V.T + rho * np.outer(s, s)
            if len(hist) > 10 and hist[-11] - f <= ftol * abs(f):
                break
        if stable is not None and pending:
            if defer and not restarts:
                return x, f, partial(_settled, stable, checked, pending)
            x, f, g = _settled(stable, checked, pending)
        if f_run0 - f <= ftol * abs(f):
            break  # the restart found nothing new
    return (x, f, None) if defer else (x, f)


def _settled(stable, checked, pending):
    """(x, f, ∇f) of the run that ended at ``pending[-1]`` (the points accepted since ``checked``, the last known
    stable one): its end, or the point before its first unstable one."""
    bad = _first_unstable(stable, pending)
    return pending[-1] if bad is None else ([checked] + pending)[bad]


# ---------------------------------------------------------------------------------------------
# Starting controllers


def embed_static(F, nc: int, a: float = 1.0, spread: float = 0.0, rng=None):
    """F̄ of the static gain F as a DOF controller: A_c = −aI, B_c = C_c = 0 (plus ``spread`` times a
    random perturbation of B_c, C_c: at B_c = C_c = 0 their gradient vanishes, the loop being
    bilinear in them)."""
    F = np.asarray(F, float)
    m, p = F.shape
    Bc, Cc = np.zeros((nc, p)), np.zeros((m, nc))
    if spread and rng is not None:
        Bc, Cc = spread * rng.standard_normal((nc, p)), spread * rng.standard_normal((m, nc))
    return dof_to_Fbar(-a * np.eye(nc), Bc, Cc, F)


def _mean(system: System, name: str):
    return np.asarray(getattr(system, name), float).mean(axis=0)


def observer_controller(system: System, rho: float = 1.0, sigma: float = 1.0):
    """(A_c, B_c, C_c) of the LQG (observer-based) controller of the delay-free mean plant A + A_h.

    State feedback K = −R⁻¹B_u'X and observer gain L = Y C_y'V⁻¹ from the two Riccati equations
    (scipy.linalg.solve_continuous_are) with Q = C_z'C_z + 10⁻³I, R = D_u'D_u + ρI,
    W = B_w B_w' + 10⁻³I, V = σI. None when a Riccati equation has no stabilising solution."""
    return _observer(system, _lqr_gain(system, rho), _kalman_gain(system, sigma))


def _observer(system: System, K, L):
    """(A_c, B_c, C_c) = (A0 + B_u K − L C_y, L, K) of :func:`observer_controller` from its two gains (None when
    either is)."""
    if K is None or L is None:
        return None
    A0 = _mean(system, "A") + _mean(system, "Ah")
    return A0 + _mean(system, "Bu") @ K - L @ _mean(system, "Cy"), L, K


# The two Riccati equations of observer_controller, each of one weight: the 16 LQG weightings of the starts need 4 of
# each, not 16 (scipy's solver took ~15 ms an equation on this machine, 0.5 s of Example 3's starts)


def _lqr_gain(system: System, rho: float):
    """K = −R⁻¹B_u'X of :func:`observer_controller` (None when its Riccati equation has no stabilising solution)."""
    A0 = _mean(system, "A") + _mean(system, "Ah")
    Bu, Cz, Du = (_mean(system, k) for k in ("Bu", "Cz", "Du"))
    n = A0.shape[0]
    try:
        X = sla.solve_continuous_are(A0, Bu, Cz.T @ Cz + 1e-3 * np.eye(n), Du.T @ Du + rho * np.eye(Bu.shape[1]))
    except (ValueError, np.linalg.LinAlgError):
        return None
    return -np.linalg.solve(Du.T @ Du + rho * np.eye(Bu.shape[1]), Bu.T @ X)


def _kalman_gain(system: System, sigma: float):
    """L = Y C_y'V⁻¹ of :func:`observer_controller` (None when its Riccati equation has no stabilising solution)."""
    A0 = _mean(system, "A") + _mean(system, "Ah")
    Bw, Cy = _mean(system, "Bw"), _mean(system, "Cy")
    n = A0.shape[0]
    try:
        Y = sla.solve_continuous_are(A0.T, Cy.T, Bw @ Bw.T + 1e-3 * np.eye(n), sigma * np.eye(Cy.shape[0]))
    except (ValueError, np.linalg.LinAlgError):
        return None
    return Y @ Cy.T / sigma


def resize_controller(Ac, Bc, Cc, nc: int):
    """The controller at order nc: balanced truncation when nc is smaller (needs A_c Hurwitz, else
    None), decoupled states A_c = −I appended when larger."""
    k = Ac.shape[0]
    if nc >= k:
        A2 = -np.eye(nc)
        A2[:k, :k] = Ac
        return A2, np.vstack([Bc, np.zeros((nc - k, Bc.shape[1]))]), np.hstack([Cc, np.zeros((Cc.shape[0], nc - k))])
    T = balancing_similarity(Ac, Bc, Cc)
    if T is None:
        return None
    Ti = np.linalg.inv(T)
    Ab, Bb, Cb = Ti @ Ac @ T, Ti @ Bc, Cc @ T
    return Ab[:nc, :nc], Bb[:nc], Cb[:, :nc]


def balancing_similarity(Ac, Bc, Cc, reg: float = 1e-10):
    """T with T⁻¹ X T⁻ᵀ = T' Y T = Σ (X, Y: the controllability and observability Gramians of
    (A_c, B_c, C_c), regularised by ``reg``·I relative to their size), Σ's entries decreasing:
    the balanced realisation x_c = T x̃_c (Laub's square-root algorithm). None unless A_c is Hurwitz."""
    if Ac.size == 0 or np.linalg.eigvals(Ac).real.max() >= 0:
        return None
    try:
        X = sla.solve_continuous_lyapunov(Ac, -Bc @ Bc.T)
        Y = sla.solve_continuous_lyapunov(Ac.T, -Cc.T @ Cc)
    except (ValueError, np.linalg.LinAlgError):
        return None
    k = Ac.shape[0]
    X = 0.5 * (X + X.T) + reg * (1 + np.abs(X).max()) * np.eye(k)
    Y = 0.5 * (Y + Y.T) + reg * (1 + np.abs(Y).max()) * np.eye(k)
    try:
        Lx, Ly = np.linalg.cholesky(X), np.linalg.cholesky(Y)
    except np.linalg.LinAlgError:
        return None
    U, s, Vt = np.linalg.svd(Ly.T @ Lx)
    return Lx @ Vt.T @ np.diag(s ** -0.5)


def starting_controllers(system: System, nc: int, static_gains=(), *, seed: int = 0, extra: int = 1):
    """(origin, F̄) starts of order nc: each static gain embedded (B_c, C_c slightly perturbed), the
    LQG controllers of the delay-free mean plant at two weightings (resized to nc), and ``extra``
    random perturbations of the first static start."""
    rng = np.random.default_rng(seed)
    m, p = system.m, system.p
    out = []
    for i, F in enumerate(static_gains):
        F = np.asarray(F, float)
        scale = 0.1 * max(1.0, float(np.abs(F).max()))
        out.append((f"static gain {i + 1} embedded", embed_static(F, nc, spread=scale * 1e-2, rng=rng)))
    Ks = {r: _lqr_gain(system, r) for r in dict.fromkeys(r for r, _ in LQG_WEIGHTS)}
    Ls = {q: _kalman_gain(system, q) for q in dict.fromkeys(q for _, q in LQG_WEIGHTS)}
    for rho, sigma in LQG_WEIGHTS:
        k = _observer(system, Ks[rho], Ls[sigma])   # observer_controller(system, rho, sigma)
        k = None if k is None else resize_controller(*k, nc)
        if k is not None:
            out.append((f"observer-based (LQG, ρ={rho:g}, σ={sigma:g})", dof_to_Fbar(*k, np.zeros((m, p)))))
    if static_gains:
        for j in range(extra):
            F = np.asarray(static_gains[0], float)
            scale = max(1.0, float(np.abs(F).max()))
            out.append((f"static gain 1 embedded, random B_c, C_c ({j + 1})", embed_static(F, nc, spread=0.3 * scale, rng=rng)))
    return out


def _static_starts(system: System, h_max: float, seed: int, keep: int = 2):
    from ._start import search_start

    return [F for _, F in search_start(system, h_max, keep=keep, seed=seed)][:keep]


def plant_margin(system: System) -> float:
    """The default damping floor σ: ``MARGIN`` × the plant's frequency scale (the spectral radius of the
    vertex-mean A + A_h, at least 1)."""
    A0 = _mean(system, "A") + _mean(system, "Ah")
    return MARGIN * max(1.0, float(np.abs(np.linalg.eigvals(A0)).max()))


def norm_design(system: System, h_max: float, nc: int, *, static_gains=None, starts=None, n_delays: int = N_DELAYS,
                max_iter: int = MAX_ITER, restarts: int = RESTARTS, seed: int = 0, margin=None,
                small_gain=None, progress=None, structure=None) -> NormDesignResult:
    """The DOF controller of order nc (nc = 0: a static gain) minimising the largest constant-delay
    H∞ norm over the vertices and ``n_delays`` delays in [0, h_max] (non-smooth BFGS, see the module).

    Parameters
    ----------
    system : the plant.
    h_max : the delay bound.
    nc : controller order (≥ 0).
    static_gains : static gains to embed as starts (default: the two best of the batched screen).
    starts : further starting F̄ of the augmented plant (list of arrays), tried first.
    n_delays, max_iter, restarts, seed : delay grid size, BFGS iterations per run, restarts, random seed.
    margin : the damping floor σ ≥ 0 of the objective (its loops shifted by σ; default :func:`plant_margin`).
        When no start has finite shifted norm, σ = 0 is used (said in ``notes``). The reported ``norm``
        is always of the unshifted loops.
    small_gain : None, or a first level γ̂ > 0: minimise instead the H∞ norm of the small-gain system
        (w, q) ↦ (z, γ̂·h_max·ẋ) of the time-varying delay (:func:`_small_gain`; delay-free, so one
        "delay" per vertex), with γ̂ set to the value reached after each of SMALL_GAIN_ROUNDS runs. The
        constant-delay norms ignore the delay's variation: their minimiser (Example 3, n_c = 4: 0.19) got
        no certificate of Corollary 2 from the fixed-controller SDPs at h_max, h_max/2, /4 or /8.
    progress : None, or a callable receiving a dict (``iteration``: evaluations so far, ``phase``: what ran
        and the value reached, marked as not certified) after each BFGS run.
    structure : None, or a :class:`~jaxdelay.structures.ControllerStructure` of order nc (bound here to the
        plant if it is not): the minimisation is over θ of F̄(θ) = F̄₀ + Σ θ_i E_i, from starts of the structure
        (``starts`` and the usual starts projected onto it, and the structured screen's best gains), so the
        controller returned is of the structure.

    Returns
    -------
    :class:`NormDesignResult`, a lower-bound-grade result: ``norm`` bounds from below any γ a
    certificate can give the controller; the controller is not certified. Needs JAX float64.

    Raises
    ------
    InputError
        A structure whose kind or order is not that of ``nc`` (field ``structure``).
    """
    t0 = time.perf_counter()
    nc = int(nc)
    margin = plant_margin(system) if margin is None else float(margin)
    robust = small_gain is not None and math.isfinite(small_gain) and small_gain > 0
    st = _bound_structure(structure, system, nc)
    plant = augment(system, nc) if nc else system
    obj = _Objective(plant, h_max, 1 if robust else n_delays, N_CHECK, margin, robust)
    if robust:
        obj.gh = float(small_gain) * float(h_max)
    if static_gains is None:
        static_gains = _static_starts(system, h_max, seed)
    cands = _candidates(system, nc, list(static_gains), starts, seed)
    if st is not None:  # the search in θ, from starts of the structure
        cands = _structured_candidates(plant, h_max, st, cands, seed)
        obj = _InTheta(obj, st)
    if robust:  # the scaling τ = 1 to start
        cands = [(o, np.concatenate([np.ravel(F), np.zeros(obj.n)])) for o, F in cands]
    rows, scored = _screen_starts(obj, cands)
    pre = []
    if not scored and margin > 0:
        pre.append(f"no start keeps every root left of −{margin:.3g}: the damping floor was dropped")
        obj.margin = 0.0
        rows, scored = _screen_starts(obj, cands)
    best = _optimise(obj, scored, rows, max_iter, restarts, progress)
    levels = []
    if robust and best is not None:
        for _ in range(SMALL_GAIN_ROUNDS - 1):
            levels.append((obj.gh / h_max, best[1]))
            if best[1] >= obj.gh / h_max:
                break  # the level is not reached: a higher one weights the delay channel more, and ends higher
            obj.gh = best[1] * float(h_max)  # the next level: the value reached
            f0, _ = obj(best[0])
            if not math.isfinite(f0):
                break
            nxt = _optimise(obj, [(best[2], best[0], f0)], rows, max_iter, 0, progress)  # no restart (see PROBE_KEEP)
            if nxt is None:
                break
            best = nxt
        levels.append((obj.gh / h_max, best[1]))
        pre.append("small-gain objective: (level γ̂, value) " + ", ".join(f"({a:.4g}, {b:.4g})" for a, b in levels)
                   + "; a value below its level is a small-gain bound (not verified)")
    kind = "dof" if nc else "sof"
    gain = (lambda x: np.ravel(x)[: obj.size].reshape(obj.shape)) if st is None else obj.gain
    if best is None:
        Fbar = gain(cands[0][1]) if cands else (np.zeros(obj.shape) if st is None else st.F0)
        return NormDesignResult(Controller.from_Fbar(Fbar, system.m, system.p, kind), math.inf, nc, float(h_max), False,
                                obj.delays, rows, obj.count, time.perf_counter() - t0, "none",
                                ["no starting controller gives stable frozen loops at every delay of the grid"])
    x, f, origin = best
    # below its level the small-gain value proves stability for every delay in [0, h_max] (see stable_along): the
    # spectral abscissa check on N_CHECK delays (~7 evaluations) is skipped there, as it is along the runs
    stable = getattr(obj, "stable_along", obj.stable)(x)
    f = obj.fine_norm(x) if (obj.margin or robust) else max(f, obj.fine_norm(x))  # only the real loops' norm bounds
    notes = pre + ([] if stable else
                   ["a frozen loop on the fine delay grid is not stable: the norm is not a valid bound"])
    ctrl = Controller.from_Fbar(gain(x), system.m, system.p, kind)
    return NormDesignResult(ctrl, f, nc, float(h_max), stable, obj.delays, rows, obj.count, time.perf_counter() - t0,
                            origin, notes, obj.margin, levels)


def _optimise(obj: _Objective, scored, rows: list, max_iter: int, restarts: int, progress=None):
    """BFGS from each scored start (a row (origin, f₀, f) each, appended to ``rows``): the best
    (x, f, origin) with finite f, or None. The small-gain objective probes its starts first (PROBE_ITER
    iterations each, no restart) and runs the full BFGS from the PROBE_KEEP best probes only."""
    what = "small-gain norm" if obj.robust else "constant-delay norm"
    stable = getattr(obj, "stable_along", obj.stable)  # an objective without the small-gain skip
    if obj.robust and len(scored) > PROBE_KEEP:
        probes = [[origin, f0, *bfgs_max(obj, F0.ravel(), max_iter=PROBE_ITER, restarts=0, bundle=obj.bundle,
                                         stable=stable, defer=True)] for origin, F0, f0 in scored]
        keep = _best_settled(probes, PROBE_KEEP)
        rows += [(o + f" (probe, {PROBE_ITER} iterations{'' if settle is None else ', end not checked'})", f0, f)
                 for o, f0, _, f, settle in probes]
        scored = [(probes[i][0], probes[i][2], probes[i][3]) for i in keep]
    ends = []
    for k, (origin, F0, f0) in enumerate(scored):
        x, f = bfgs_max(obj, F0.ravel(), max_iter=max_iter, restarts=restarts, bundle=obj.bundle, stable=stable)
        rows.append((origin, f0, f))
        if progress is not None:
            progress({"iteration": obj.count, "phase": f"norm design, start {k + 1}/{len(scored)}: {what} "
                                                       f"{f0:.4g} -> {f:.4g} (not certified)"})
        if math.isfinite(f):
            ends.append((x, f, origin))
    if not ends:
        return None
    fmin = min(e[1] for e in ends)
    ties = [e for e in ends if e[1] <= fmin * (1 + TIE_RTOL)]
    if not obj.robust or len(ties) == 1:
        return min(ends, key=lambda e: e[1])
    # the small-gain value is flat (Example 2, n_c = 2: 5 of 6 starts end at 1.994, their certified γ after the
    # descent 1.9615 to 1.9753): among its ties, the smallest constant-delay norm (the controller's own floor)
    return min(ties, key=lambda e: obj.fine_norm(e[0]))


def _best_settled(probes, keep: int) -> list:
    """Indices of the ``keep`` probes [origin, f₀, x, f, settle] of least finite f, in order, the end of a run checked
    only where it is a candidate: a stability check costs ~40 evaluations (41 delays, the spectral abscissa), and a
    probe that does not reach the level of the small-gain proof needs one. A check can only raise a probe's f (see
    :func:`bfgs_max`), so taking the least f first and checking it gives the probes (and their order: ties by
    index) that checking every probe first and sorting gave. The probes checked are updated in place."""
    heap = [(p[3], i) for i, p in enumerate(probes) if math.isfinite(p[3])]
    heapq.heapify(heap)
    out = []
    while heap and len(out) < keep:
        f, i = heapq.heappop(heap)
        p = probes[i]
        if p[4] is None:
            out.append(i)
            continue
        p[2], p[3], _ = p[4]()
        p[4] = None
        if math.isfinite(p[3]):
            heapq.heappush(heap, (p[3], i))
    return out


def _candidates(system: System, nc: int, static_gains: list, starts, seed: int):
    """(origin, F̄) starts: the given ones first, then the embedded static gains and observer-based
    controllers (nc ≥ 1, :func:`starting_controllers`) or the static gains themselves (nc = 0)."""
    cands = [(f"given start {i + 1}", np.asarray(s, float)) for i, s in enumerate(starts or [])]
    if nc:
        return cands + starting_controllers(system, nc, static_gains, seed=seed)
    return cands + [(f"static gain {i + 1}", np.asarray(F, float)) for i, F in enumerate(static_gains)]


def _bound_structure(structure, system: System, nc: int):
    """The structure bound to the plant (None stays None), checked against the order ``nc``."""
    if structure is None:
        return None
    from ..errors import InputError

    st = structure if structure.bound else structure.bind(system)
    if (st.m, st.p) != (system.m, system.p) or st.nc != nc or st.kind.is_dof != bool(nc):
        raise InputError(f"the structure {st!r} (order {st.nc}, m = {st.m}, p = {st.p}) does not fit a norm design of "
                         f"order {nc} for m = {system.m}, p = {system.p}", field="structure")
    return st


STRUCTURED_SCREEN_KEEP = 3  # the structured screen's best gains added to the starts


def _structured_candidates(plant: System, h_max: float, st, cands, seed: int):
    """(origin, θ) starts of the structure ``st``: each F̄ start projected onto it (fixed entries at their
    values), then the structured screen's best gains (:func:`jaxdelay.synthesis._start.search_start`)."""
    from ._start import search_start

    out = [(o if st.violation(F) is None else o + ", projected onto the structure", st.params(st.project(F)))
           for o, F in ((o, np.reshape(F, st.shape)) for o, F in cands if np.size(F) == st.mask.size)]
    for k, (lb, F) in enumerate(search_start(plant, h_max, keep=STRUCTURED_SCREEN_KEEP, seed=seed, structure=st)):
        out.append((f"structured screen {k + 1} (lower bound {lb:.4g})", st.params(F)))
    return out


def _screen_starts(obj: _Objective, cands):
    """The starts worth optimising, (origin, F̄, f(F̄)): every stable one except the observer-based
    starts beyond the ``LQG_KEEP`` best; and the rows (origin, f₀, f) of those left out (f₀ = inf:
    unstable; f = NaN: not optimised)."""
    rows, scored = [], []
    for origin, F0 in cands:
        f0, _ = obj(F0.ravel())
        if not math.isfinite(f0):
            rows.append((origin, math.inf, math.inf))
        else:
            scored.append((origin, F0, f0))
    lqg = sorted((c for c in scored if c[0].startswith("observer")), key=lambda c: c[2])
    scored = [c for c in scored if not c[0].startswith("observer")] + lqg[:LQG_KEEP]
    rows += [(o, f0, math.nan) for o, _, f0 in lqg[LQG_KEEP:]]  # not optimised
    return rows, scored


# ---------------------------------------------------------------------------------------------
# Certification of a given (possibly large, badly scaled) DOF controller


def balance_controller(controller: Controller) -> tuple[Controller, np.ndarray]:
    """The same controller in balanced state coordinates x_c = T x̃_c (same transfer function).

    (A_c, B_c, C_c) ↦ (T⁻¹A_cT, T⁻¹B_c, C_cT) with T from :func:`balancing_similarity` when A_c is
    Hurwitz, else the diagonal scaling of ``scipy.linalg.matrix_balance`` of [[A_c, B_c], [C_c, 0]]
    restricted to the controller states. Returns (controller, T)."""
    Ac, Bc, Cc, Dc = controller.Ac, controller.Bc, controller.Cc, controller.Dc
    T = balancing_similarity(Ac, Bc, Cc)
    if T is None or not np.all(np.isfinite(T)) or np.linalg.cond(T) > 1e12:
        nc = Ac.shape[0]
        k = nc + max(Bc.shape[1], Cc.shape[0])
        M = np.zeros((k, k))  # [[A_c, B_c], [C_c, 0]], padded square
        M[:nc, :nc], M[:nc, nc:nc + Bc.shape[1]], M[nc:nc + Cc.shape[0], :nc] = Ac, Bc, Cc
        _, (scale, _) = sla.matrix_balance(M, permute=False, separate=True)
        T = np.diag(scale[:nc])
    Ti = np.linalg.inv(T)
    return Controller.dof(Ti @ Ac @ T, Ti @ Bc, Cc @ T, Dc), T


MARGIN_TARGETS = (1.25, 2.0, 4.0)  # the fixed γ of the margin-SDP fallback, in units of the norm lower bound


def certify_controller(system: System, controller: Controller, h_max: float, d, condition, *, lower_bound=None,
                       structure=None):
    """Smallest certified γ for a fixed DOF controller, made robust to its scaling and to one solver.

    The controller is first put in balanced coordinates (:func:`balance_controller`); the fixed-gain
    SDP is then solved from the balanced coordinates T = P₀^{-1/2} of the augmented loop, P₀ the
    Lyapunov matrix of its delay-free loop (:func:`jaxdelay.lmi.analysis.lyapunov_guess`), and, if
    that fails, from the user's coordinates; both re-balance as :func:`solve_fixed_gain` does.
    When neither certifies and ``lower_bound`` (the loop's constant-delay norm) is given, margin SDPs at
    the fixed γ = ``MARGIN_TARGETS`` × lower_bound follow (Clarabel, then SCS, balanced coordinates):
    a min-γ SDP ends on the boundary of its feasible set, where an interior-point solver can fail
    (Clarabel's ``solver_error`` on some BLAS builds), while a margin SDP at a γ above the optimum has a
    strictly feasible interior that the exact verifier can accept.
    Returns (certificate or None, balanced controller, the :class:`~jaxdelay.types.SolveCount` of
    its SDPs, reasons).

    With a ``structure`` that fixes some entries (PI: B_c = I, A_c = 0) the controller keeps its own
    coordinates (a change of controller state would move the fixed entries): the same balancing is made a
    change of the SDP's coordinates instead, x̄ = diag(I, T) x̃ (for a fixed gain the SDP sees only the closed
    loop, which the two changes map alike), so the certificate is of the structured controller itself.
    """
    from ..certificate import dof_controller
    from ..lmi import DESIGN_CHAIN
    from ..lmi.analysis import balancing_transform, lyapunov_guess, solve_fixed_gain

    balanced, Tc = balance_controller(controller)
    keep = structure is not None and not structure.unstructured
    ctrl = controller if keep else balanced
    plant = ctrl.plant(system)
    P0 = lyapunov_guess(plant, balanced.Fbar)
    tries = [balancing_transform(P0)] if P0 is not None else []
    tries.append(None)
    if keep:  # the balanced controller's coordinates, as SDP coordinates of the structured one
        outer = sla.block_diag(np.eye(system.n), Tc)
        tries = [outer if T is None else outer @ T for T in tries]
    best, solves, reasons = None, SolveCount(), []
    for T in tries:
        out = solve_fixed_gain(system, plant, ctrl.Fbar, dof_controller(ctrl.Fbar, ctrl.m, ctrl.p), h_max, d, None,
                               condition, T=T, chain=DESIGN_CHAIN)
        cert, why = out.cert, out.reasons
        solves += out.count
        if cert is not None and (best is None or cert.gamma < best.gamma):
            best = cert
        if cert is not None:
            break
        reasons = why
    if best is None and lower_bound is not None and math.isfinite(lower_bound) and lower_bound > 0:
        best, why = _certify_by_margin(system, plant, ctrl, h_max, d, condition, lower_bound, tries[0], solves)
        reasons = reasons + why
    return best, ctrl, solves, ([] if best is not None else reasons)


def _certify_by_margin(system, plant, ctrl, h_max, d, condition, lower_bound, T, solves):
    """(certificate or None, reasons): the margin SDP at γ = k × ``lower_bound`` for k in MARGIN_TARGETS, the
    first that verifies (its SDPs added to ``solves``)."""
    from ..certificate import dof_controller
    from ..lmi.analysis import certify_at
    from ..lmi.conditions import get_condition

    cond = get_condition(condition, dof=True, d=d) if isinstance(condition, str) else condition
    for k in MARGIN_TARGETS:
        cert, _, att = certify_at(system, plant, ctrl.Fbar, dof_controller(ctrl.Fbar, ctrl.m, ctrl.p), h_max, d, cond,
                                  k * lower_bound, chain=["CLARABEL", "SCS"], T=T)
        solves.add(att)
        if cert is not None:
            return cert, []
    return None, [f"no margin SDP verified at γ = {', '.join(f'{k * lower_bound:.4g}' for k in MARGIN_TARGETS)}"]
