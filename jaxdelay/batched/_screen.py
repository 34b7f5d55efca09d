"""Screening of a batch of gains: necessary conditions and lower bounds on any certified γ.

A certificate of Theorem 1 / Corollary 1 at (h_max, d, γ) covers every frozen loop (constant α in
the polytope, constant delay in (0, h_max]), so each frozen loop must be stable and its H∞ norm
must be ≤ γ. Checking a finite set of such loops therefore gives necessary conditions, and the
largest H∞ norm found is a **lower bound** on any γ that can be certified. The L2 gain measured in
simulation under a varying delay and a switching parameter, with an adversarial disturbance, is a
second lower bound (of the worst-case L2 gain, which any certified γ bounds from above).
"""
from __future__ import annotations

from functools import partial
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .._aot import cached
from .._system import ClosedLoop, System, closed_loop, make_vertex
from ..errors import InputError
from ._hinf_range import range_rows
from ._roots import DEFAULT_NODES, spectral_abscissa
from ._simulate import simulate


def polytope_points(n_vertices: int, n_samples: int = 16, n_edge: int = 1, seed: int = 0) -> np.ndarray:
    """Convex weights of points of the polytope: the vertices, edge points and interior samples.

    Parameters
    ----------
    n_vertices : int
        N, the number of vertices.
    n_samples : int
        Dirichlet(1, …, 1) samples of the interior.
    n_edge : int
        Evenly spaced interior points on every edge.
    seed : int
        Seed of the samples.

    Returns
    -------
    numpy.ndarray, shape (P, N)
        The vertices first; ``[[1]]`` for one vertex.
    """
    N = int(n_vertices)
    pts = [np.eye(N)]
    if N > 1:
        t = np.arange(1, n_edge + 1) / (n_edge + 1)
        for i in range(N):
            for j in range(i + 1, N):
                e = np.zeros((len(t), N))
                e[:, i] = 1 - t
                e[:, j] = t
                pts.append(e)
        if n_samples > 0:
            pts.append(np.random.default_rng(seed).dirichlet(np.ones(N), size=n_samples))
    return np.concatenate(pts, axis=0)


def frozen_loops(system: System, F, alpha):
    """Closed loops at convex weights ``alpha`` for a batch of gains.

    The plant is combined first and then closed (so products B_u F C_y that are not affine in α
    are handled exactly).

    Parameters
    ----------
    system : System
    F : array (..., m, p)
        Gains.
    alpha : array (P, N)
        Convex weights (:func:`polytope_points`).

    Returns
    -------
    ClosedLoop
        JAX arrays of shape (..., P, rows, cols).

    Raises
    ------
    InputError
        For a delayed measurement (``Cyh``) with D_u ≠ 0: z then holds x(t − h), which these kernels (z = C x + D w)
        do not model; the LMI conditions and the exact verifier do.
    """
    # a traced plant (a jitted caller's argument) has no values to check: its caller checked the concrete one
    traced = isinstance(system.Du, jax.core.Tracer) or isinstance(system.Cyh, jax.core.Tracer)
    delayed_z = system.Cyh is not None and not traced and np.any(np.asarray(system.Du) != 0) \
        and np.any(np.asarray(system.Cyh) != 0)
    if delayed_z:
        raise InputError("a delayed measurement (Cyh) with Du ≠ 0 puts x(t−h) in z; the batched closed-loop kernels "
                         "(screens, bounds, simulation, plots) model z = C x + D w only: set Du = 0 here", field="Du")
    F = jnp.asarray(F)
    alpha = jnp.asarray(alpha, dtype=F.dtype if jnp.issubdtype(F.dtype, jnp.floating) else None)
    mats = {k: jnp.asarray(getattr(system, k), dtype=alpha.dtype) for k in system.names()}
    return _frozen_cached(mats, F, alpha)



@jax.jit
def _frozen_loops(mats, F, alpha):
    """:func:`frozen_loops` on arrays, one compiled function (per shape) instead of ~15 dispatched
    operations, each compiled on its first use in a process."""
    v = make_vertex(**{k: jnp.einsum("pn,nij->pij", alpha, M) for k, M in mats.items()})
    cl = closed_loop(v, F[..., None, :, :])
    shape = cl.A.shape[:-2]
    return ClosedLoop(*(jnp.broadcast_to(M, shape + M.shape[-2:]) for M in cl[:5]))  # Ch = 0 here (frozen_loops)


_frozen_cached = cached(_frozen_loops)   # the program's exported-function cache (off in the library)


class ScreenResult(NamedTuple):
    """Result of :func:`screen` for gains F of batch shape (...).

    Attributes
    ----------
    stable : array (...) of bool
        Every frozen loop checked is exponentially stable at every constant delay in [0, h_max] (its
        delay margin exceeds h_max; necessary for any certificate: False proves that no γ can be
        certified at this h_max).
    abscissa_max : array (...)
        Largest spectral abscissa over all points and delays checked (NaN unless ``roots=True``).
    gamma_lower : array (...)
        Largest constant-delay H∞ norm over all points (inf when not stable): a lower bound on any
        certifiable γ. NaN when ``hinf=False``.
    abscissa, hinf : array (..., P, H)
        Per polytope point and delay (abscissa NaN unless ``roots=True``).
    alpha : array (P, N)
        The polytope points.
    delays : array (H,)
        The constant delays.
    margin : array (..., P)
        The delay margin of each frozen loop (:func:`jaxdelay.delay_margin`).
    """

    stable: Any
    abscissa_max: Any
    gamma_lower: Any
    abscissa: Any
    hinf: Any
    alpha: Any
    delays: Any
    margin: Any = None


def screen(system: System, F, h_max, *, n_delays: int = 11, n_samples: int = 16, n_edge: int = 1,
           seed: int = 0, hinf: bool = True, roots: bool = False, N: int = DEFAULT_NODES) -> ScreenResult:
    """Necessary conditions and the γ lower bound for a batch of gains (frozen loops).

    Parameters
    ----------
    system : the plant (for a DOF controller pass ``augment(system, nc)`` and F̄).
    F : (..., m, p) batch of gains.
    h_max : the delay bound. Stability is decided for every constant delay in [0, h_max] by the
        delay margin (one n²×n² eigenproblem per frozen loop); the H∞ norms are evaluated at the
        constant delays ``linspace(0, h_max, n_delays)`` (:func:`hinf_norm_range`, fused).
    n_samples, n_edge, seed : interior points of the polytope (see :func:`polytope_points`).
    hinf : also compute the H∞ norms (the γ lower bound); otherwise only stability.
    roots : also compute the spectral abscissa at each delay (one collocation eigenproblem per
        delay and point: the expensive path, off by default).
    N : collocation size for the roots.

    Returns
    -------
    :class:`ScreenResult`. Nothing raises inside: non-finite gains give NaN margins and
    ``stable = False``.

    Notes
    -----
    Every quantity is a lower bound or a necessary condition, never a certificate: the delay
    grid of the norms and the polytope samples are finite, and frozen loops ignore the variation
    of h(t), α(t). The batched calls chunk large batches, so memory stays bounded.
    """
    alpha = polytope_points(system.n_vertices, n_samples, n_edge, seed)
    F = jnp.asarray(F)
    dt = jnp.result_type(F.dtype, jnp.float32)
    delays = jnp.linspace(0.0, jnp.asarray(h_max, dt), int(n_delays), dtype=dt)
    cl = frozen_loops(system, F, jnp.asarray(alpha, dt))
    ex = lambda M: M[..., None, :, :]          # add the delay axis before the matrix axes
    # one compiled program per plant shape for both (range_rows; traced arguments take the direct path)
    g, margin, _, _, _ = range_rows(cl.A, cl.Ah, cl.B, cl.C, cl.D, delays, norms=hinf)
    a = spectral_abscissa(ex(cl.A), ex(cl.Ah), delays, N=N) if roots else None
    stable, amax, glow, a, g = _tail_cached(margin, g, a, jnp.asarray(h_max, margin.dtype), H=int(n_delays))
    return ScreenResult(stable, amax, glow, a, g, alpha, delays, margin)


@partial(jax.jit, static_argnames=("H",))
def _tail(margin, g, a, h_max, H):
    """:func:`screen`'s verdicts from the margins, norms ``g`` (None: not computed) and abscissae ``a``
    (None: not computed): one compiled function instead of a handful of dispatched operations."""
    stable = jnp.all(margin > h_max, axis=-1)
    if g is None:
        g = jnp.full(margin.shape + (H,), jnp.nan, margin.dtype)
        glow = jnp.full(stable.shape, jnp.nan, margin.dtype)
    else:
        glow = jnp.where(stable, g.max(axis=(-2, -1)), jnp.inf)
    if a is None:
        a = jnp.full(g.shape, jnp.nan, margin.dtype)
        amax = jnp.full(stable.shape, jnp.nan, margin.dtype)
    else:
        a = jnp.where(jnp.isnan(a), jnp.inf, a)
        amax = a.max(axis=(-2, -1))
    return stable, amax, glow, a, g


_tail_cached = cached(_tail)


# ---------------------------------------------------------------------------------------------
# Time-varying delay and parameter: profiles and the adversarial simulated gain


def delay_profile(kind: str, h_max: float, d: float | None, steps: int, dt: float, seed: int = 0) -> np.ndarray:
    """A delay h(t) at t_k = k·dt with 0 ≤ h ≤ h_max and ḣ ≤ d (d None: any rate).

    Parameters
    ----------
    kind : {"constant", "sawtooth", "random"}
        ``constant``: h_max. ``sawtooth``: rises with slope d from 0 to h_max, then drops to 0 (drops are
        allowed: d bounds ḣ from above only); d None or d ≥ 1 uses slope 1 with the same shape.
        ``random``: random targets in [0, h_max] held for random times, approached upwards at rate d
        (jumps when d is None), downwards at once.
    h_max : float
    d : float or None
    steps : int
    dt : float
    seed : int
        For ``random``.

    Returns
    -------
    numpy.ndarray, shape (steps,)

    Raises
    ------
    ValueError
        For an unknown ``kind``.
    """
    t = np.arange(steps) * dt
    if kind == "constant":
        return np.full(steps, float(h_max))
    slope = 1.0 if (d is None or d >= 1.0) else float(d)
    if kind == "sawtooth":
        if slope <= 0:
            return np.full(steps, float(h_max))
        return np.mod(slope * t, h_max)
    if kind == "random":
        rng = np.random.default_rng(seed)
        h = np.empty(steps)
        cur, target, left = 0.0, rng.uniform(0, h_max), 0
        for k in range(steps):
            if left <= 0:
                target, left = rng.uniform(0, h_max), int(rng.integers(max(1, int(0.2 / dt)), max(2, int(2.0 / dt))))
            left -= 1
            if target < cur or d is None:
                cur = target
            else:
                cur = min(target, cur + float(d) * dt)
            h[k] = cur
        return h
    raise ValueError(f"unknown delay profile {kind!r}; use constant, sawtooth or random")


def switching_schedule(n_vertices: int, steps: int, dt: float, period: float = 1.0) -> np.ndarray:
    """Vertex index at each step, cycling through the vertices every ``period`` seconds.

    Parameters
    ----------
    n_vertices, steps : int
    dt, period : float

    Returns
    -------
    numpy.ndarray of int, shape (steps,)
    """
    k = np.floor(np.arange(steps) * dt / period).astype(int)
    return np.mod(k, max(int(n_vertices), 1))


class GainResult(NamedTuple):
    """Result of :func:`simulated_gain`.

    Attributes
    ----------
    gain : array (...)
        ‖z‖/‖w‖ of the worst disturbance found: a lower bound on the worst-case L2 gain.
    w : array (..., steps, q)
        That disturbance (unit L2 norm).
    history : array (iters, ...)
        The gain after each power iteration.
    h : array (steps,)
        The delay profile used.
    vertex : array (steps,)
        The active vertex at each step.
    """

    gain: Any
    w: Any
    history: Any
    h: Any
    vertex: Any


def simulated_gain(system: System, F, h_max, d=None, *, T: float = 20.0, dt: float = 1e-2, iters: int = 12,
                   profile: str = "sawtooth", switch_period: float = 1.0, seed: int = 0) -> GainResult:
    """Adversarial L2 gain in simulation: power iteration w ← ∇_w ½‖z(w)‖² (= G*G w) through ``jax.grad``.

    The closed loop of each gain F is simulated under the delay profile (:func:`delay_profile`, slope
    ≤ d) and the parameter switching between vertices every ``switch_period`` seconds. The map w ↦ z
    is linear, so power iteration on G*G converges to the worst disturbance on the horizon T; every
    iterate's ‖z‖/‖w‖ is a valid **lower bound** on the worst-case L2 gain, which any certified γ
    bounds from above. Discretisation: Heun, dt.

    Parameters
    ----------
    system : System
    F : array (..., m, p)
        Gains (F̄ on the augmented plant for DOF).
    h_max : float
    d : float, optional
        Delay-rate bound of the profile.
    T, dt : float
        Horizon and step (s).
    iters : int
        Power iterations.
    profile : str
        :func:`delay_profile` kind.
    switch_period : float
        Seconds between vertex switches.
    seed : int

    Returns
    -------
    GainResult
    """
    steps = int(round(T / dt))
    F = jnp.asarray(F)
    fdt = jnp.result_type(F.dtype, jnp.float32)
    h = jnp.asarray(delay_profile(profile, h_max, d, steps, dt, seed), fdt)
    vtx = switching_schedule(system.n_vertices, steps, dt, switch_period)
    # closed loops at the vertices, then gathered per step: (..., steps, rows, cols)
    cl = frozen_loops(system, F, jnp.asarray(np.eye(system.n_vertices), fdt))
    if system.n_vertices > 1:
        idx = jnp.asarray(vtx)
        cl = type(cl)(*(jnp.take(M, idx, axis=-3) for M in cl))
    else:
        cl = type(cl)(*(M[..., 0, :, :] for M in cl))
    batch = F.shape[:-2]
    q = system.q
    w0 = jax.random.normal(jax.random.PRNGKey(seed), batch + (steps, q), fdt)

    def normalise(w):
        nrm = jnp.sqrt(dt * jnp.sum(w * w, axis=(-2, -1), keepdims=True))
        return w / jnp.where(nrm > 0, nrm, 1.0)

    def energy(w):
        r = simulate(*cl, h, w, dt, h_max=h_max, save_x=False)
        return r.energy_z

    @jax.jit
    def it(w, _):
        ez, g = jax.value_and_grad(lambda w: 0.5 * jnp.sum(energy(w)))(w)
        ez = energy(w)
        return normalise(g), jnp.sqrt(ez)  # w has unit norm, so sqrt(ez) is the gain

    w = normalise(w0)
    hist = []
    best = jnp.zeros(batch, fdt)
    best_w = w
    for _ in range(int(iters)):
        w_new, gain = it(w, None)
        gain = jnp.where(jnp.isfinite(gain), gain, jnp.inf)
        better = gain > best
        best = jnp.where(better, gain, best)
        best_w = jnp.where(better[..., None, None], w, best_w)
        hist.append(gain)
        w = w_new
    return GainResult(best, best_w, jnp.stack(hist), h, vtx)
