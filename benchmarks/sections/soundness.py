"""Bench section ``soundness`` (issue 15): a campaign of random plants, every certificate checked
three independent ways.

For each random plant (n = 1–4 states, 1–3 vertices, some open-loop unstable, random feedthroughs,
vertex-varying A, A_h, B_w, C_z, D_zw and one side of the loop — B_u or C_y — so that vertex LMIs
are a proof) a fixed gain is certified (:func:`jaxdelay.lmi.analysis.analyze`) under one of the
registered conditions (:func:`jaxdelay.lmi.conditions.families`, cycled so that every family and
both controller kinds, SOF and DOF, are covered; a newly registered family is picked up without
editing this file); every ``design_every``-th plant is also designed (:func:`jaxdelay.design`),
the designs cycling through the families as well and half of the DOF designs using their dynamics
(``dynamics=True``).
Every certificate is then checked

1. by the exact verifier (:func:`jaxdelay.verify`);
2. against the constant-delay H∞ norm at every vertex and at delays 0 … h_max
   (:func:`jaxdelay.hinf_norm`): a necessary condition, the norm is never above γ;
3. by an adversarial simulation (:func:`jaxdelay.simulated_gain`: power iteration on the
   disturbance, sawtooth delay with slope ≤ d — slope 1 for any-rate conditions — and the
   parameter switching between vertices): the measured gain is a lower bound on the worst-case L2
   gain, never above γ beyond the discretisation allowance ``1e-3 + 10·dt`` (relative, as
   ``jaxdelay simulate`` uses).

A certificate failing any check is counted *false*. Rows report tried / certified / false, the
largest norm/γ and simulated-gain/γ ratios, and the wall time; ``--count N`` sets the number of
plants (default 8, ``--quick`` 4).
"""
from __future__ import annotations

import math
import time

import numpy as np

TITLE = "soundness campaign (issue 15): random plants, every certificate checked by verify, H∞ norm and simulation"
DEFAULT_COUNT, QUICK_COUNT = 8, 4
SIM_T, SIM_DT, SIM_ITERS = 8.0, 0.02, 6
SIM_TOL = 1e-3 + 10 * SIM_DT
NORM_TOL = 1e-6
N_DELAYS = 5


def random_plant(seed: int, loop: str | None = None, n_max: int = 4):
    """A random polytopic plant (see the module docstring); returns (System, description).

    ``loop`` ("Cyh" or "Buh"): a delay in the loop (docs/theory.md): a delayed measurement (D_u = 0, so that the
    batched checks' z = C x + D w is exact) or a delayed input (D_yw = 0; B_u = 0 in half the plants, a pure input
    delay); n up to ``n_max``, p < n where n > 1 (partial measurements), open-loop unstable vertices in about half.
    """
    from jaxdelay._system import make_system

    rng = np.random.default_rng(seed)
    n, N = int(rng.integers(1, n_max + 1)), int(rng.integers(1, 4))
    m, p, q, r = (int(rng.integers(1, 3)) for _ in range(4))
    if loop is not None and n > 1:
        p = min(p, n - 1)
    unstable = rng.random() < (0.5 if loop else 0.3)
    side = "Bu" if rng.random() < 0.5 else "Cy"
    common = {"Bu": rng.normal(size=(n, m)), "Cy": rng.normal(size=(p, n))}
    if rng.random() < 0.5 and loop != "Buh":
        common["Dyw"] = 0.3 * rng.normal(size=(p, q))
    if rng.random() < 0.5 and loop != "Cyh":
        common["Du"] = 0.3 * rng.normal(size=(r, m))
    pair = {"Cyh": "Cy", "Buh": "Bu"}.get(loop)   # the loop matrix varies with its partner (Cy or Bu)
    if loop is not None:
        common[loop] = rng.normal(size=common[pair].shape)
        if loop == "Buh" and rng.random() < 0.5:
            common["Bu"] = np.zeros((n, m))
    # the gain first, then A_i = A0_i − B_u,i F C_y,i with A0_i Hurwitz: F stabilises every vertex (at
    # h = 0) by construction while A_i itself may be unstable
    F = rng.normal(size=(m, p)) * (rng.uniform(0.5, 2.0) if unstable else rng.uniform(0.0, 0.5))
    verts = []
    for _ in range(N):
        A0 = rng.normal(size=(n, n))
        A0 -= (np.linalg.eigvals(A0).real.max() + rng.uniform(0.5, 2.0)) * np.eye(n)
        v = {"Ah": 0.3 * rng.normal(size=(n, n)) / n, "Bw": rng.normal(size=(n, q)), "Cz": rng.normal(size=(r, n))}
        if rng.random() < 0.5:
            v["Dzw"] = 0.2 * rng.normal(size=(r, q))
        v[side] = common[side] * (1 + 0.3 * rng.normal(size=common[side].shape))  # one side of B_u F C_y varies
        if pair == side:
            v[loop] = common[loop] * (1 + 0.3 * rng.normal(size=common[loop].shape))
        Bu, Cy = v.get("Bu", common["Bu"]), v.get("Cy", common["Cy"])
        if loop == "Cyh":   # at h = 0 the loop is A + A_h + B_u F (C_y + C_yh): Hurwitz up to A_h
            Cy = Cy + v.get("Cyh", common["Cyh"])
        elif loop == "Buh":
            Bu = Bu + v.get("Buh", common["Buh"])
        v["A"] = A0 - Bu @ F @ Cy
        verts.append(v)
    shared = {k: v for k, v in common.items() if k != side and not (pair == side and k == loop)}
    # shapes of optional matrices must agree across vertices: give Dzw everywhere or nowhere
    if any("Dzw" in v for v in verts):
        for v in verts:
            v.setdefault("Dzw", np.zeros((r, q)))
    sys_ = make_system(source=f"random:{seed}", vertices=verts, **shared)
    open_loop = max(np.linalg.eigvals(v["A"] + v["Ah"]).real.max() for v in verts)
    tag = f", delayed {'measurement' if loop == 'Cyh' else 'input'}" if loop else ""
    return sys_, F, f"n={n} N={N} m={m} p={p} {'unstable' if open_loop > 0 else 'stable'} open loop, varying {side}{tag}"


def conditions(dof: bool, d, only=None):
    """One condition of every registered family for this controller kind and rate bound (generic:
    the first accepted name that parses, with ``-N`` orders set to 1); ``only``: those families only."""
    from jaxdelay.errors import InputError
    from jaxdelay.lmi.conditions import families

    out = []
    for fam, cls in sorted(families().items()):
        if only is not None and fam not in only:
            continue
        for name in cls.names_accepted():
            name = name.replace("-N", "-1").replace("N", "1") if name.endswith("N") else name
            try:
                c = cls.parse(name, dof=dof, d=d)
            except InputError:
                c = None
            if c is not None:
                out.append(c)
                break
    return out


def stabilising_gain(plant, rng, tries: int = 40):
    """A gain F with A_c and A_c + A_h Hurwitz at every vertex (None if none of ``tries`` random ones)."""
    from jaxdelay._system import closed_loop

    for k in range(tries):
        F = np.zeros((plant.m, plant.p)) if k == 0 else rng.normal(size=(plant.m, plant.p)) * rng.uniform(0.1, 2.0)
        ok = True
        for v in plant.vertices():
            cl = closed_loop(v, F)
            if max(np.linalg.eigvals(cl.A).real.max(), np.linalg.eigvals(cl.A + cl.Ah).real.max()) > -0.05:
                ok = False
                break
        if ok:
            return F
    return None


# Every check runs on loops padded to one shape, so that JAX compiles each check once per process
# (a campaign meets dozens of (n, N, q, r) combinations). Padding is exact: extra states are
# decoupled (ẋ = −x, no input, not measured), extra disturbance columns and output rows are zero,
# and extra vertices repeat vertex 1 (the switching schedule only visits the real ones).
PAD_N, PAD_V, PAD_Q, PAD_R = 6, 3, 2, 2
H_BUFFER = 1.6  # ring-buffer bound of the simulation (≥ every h_max the campaign draws)


def _pad_loops(cl):
    N = cl.A.shape[0]
    out = []
    for M, (rows, cols, diag) in zip(cl, ((PAD_N, PAD_N, -1.0), (PAD_N, PAD_N, 0.0), (PAD_N, PAD_Q, 0.0),
                                          (PAD_R, PAD_N, 0.0), (PAD_R, PAD_Q, 0.0))):
        P = np.zeros((PAD_V, rows, cols))
        if diag:
            P[:] = diag * np.eye(rows)
        P[:N, :M.shape[1], :M.shape[2]] = M
        P[N:] = P[0]
        out.append(P)
    return out


_JIT = {}


def _norms_fn():
    import jax

    from jaxdelay.batched import hinf_norm

    if "norm" not in _JIT:
        _JIT["norm"] = jax.jit(lambda A, Ah, B, C, D, h: hinf_norm(A[:, None], Ah[:, None], B[:, None], C[:, None],
                                                                    D[:, None], h[None, :]))
    return _JIT["norm"]


def _sim_fn(steps):
    """Power iteration w ← ∇_w ½‖z‖² through :func:`jaxdelay.simulate` (per-step matrices)."""
    import jax
    import jax.numpy as jnp

    from jaxdelay.batched import simulate

    if ("sim", steps) not in _JIT:
        def energy(mats, h, w):
            return simulate(*mats, h, w, SIM_DT, h_max=H_BUFFER, save_x=False).energy_z

        def gain(mats, h, w0):
            def body(w, _):
                w = w / jnp.sqrt(SIM_DT * jnp.sum(w * w))
                ez, g = jax.value_and_grad(lambda w: 0.5 * energy(mats, h, w))(w)
                return g, jnp.sqrt(2 * ez)
            _, gains = jax.lax.scan(body, w0, None, length=SIM_ITERS)
            return jnp.max(jnp.where(jnp.isfinite(gains), gains, jnp.inf))
        _JIT[("sim", steps)] = jax.jit(gain)
    return _JIT[("sim", steps)]


FINE = 10  # the fallback simulation's step is SIM_DT / FINE at least
FINE_STEP_MODE = 0.5  # … and small enough that dt·|λ| ≤ this for the loop's fastest mode


def fine_factor(fastest_mode: float) -> int:
    """Substeps per SIM_DT of the fallback simulation: at least :data:`FINE`, and enough that
    Heun's method is stable on the loop's fastest (stiff, real) mode, dt·|λ|max ≤ FINE_STEP_MODE
    (its real stability interval is dt·λ ∈ (−2, 0)). A fixed factor of 10 left loops with
    |λ| ≈ 6000 diverging at dt = 0.002 and flagged as false when they were only stiff."""
    need = SIM_DT * fastest_mode / FINE_STEP_MODE if math.isfinite(fastest_mode) else FINE
    return int(max(FINE, math.ceil(need)))


def _fine_ratio(cl, vtx, h_max, rate, w0, seed, fine: int = FINE) -> float:
    """‖z‖/‖w‖ of one disturbance (the campaign's start w0, held over each coarse step) in a NumPy
    method-of-steps simulation at dt = SIM_DT/fine (``fine`` from :func:`fine_factor`): Heun's method, the delayed state by linear
    interpolation of the stored trajectory (zero initial history), the same switching and delay
    profile. Used only when the jitted simulation diverged at SIM_DT, to tell a stiff loop (bounded
    at the finer step) from an unstable one (diverges there too: then the certificate is false)."""
    from jaxdelay.batched import delay_profile

    A, Ah, B, C, D = (np.asarray(M, float) for M in cl)
    dt = SIM_DT / fine
    steps = len(vtx) * fine
    h = delay_profile("sawtooth", h_max, rate, steps + 1, dt, seed)
    v = np.repeat(np.asarray(vtx), fine)
    w = np.repeat(np.asarray(w0, float)[:, : B.shape[2]], fine, axis=0)
    X = np.zeros((steps + 1, A.shape[1]))

    def delayed(t_idx, x_now):
        s = t_idx - h[t_idx] / dt
        if s <= 0:  # zero initial history, and x(0) = 0
            return np.zeros_like(x_now)
        i = int(np.floor(s))
        frac = s - i
        hi = x_now if i + 1 >= t_idx else X[i + 1]
        return (1 - frac) * X[i] + frac * hi

    ez = ew = 0.0
    for k in range(steps):
        j = v[k]
        f = lambda t_idx, x: A[j] @ x + Ah[j] @ delayed(t_idx, x) + B[j] @ w[k]
        k1 = f(k, X[k])
        xp = X[k] + dt * k1
        X[k + 1] = X[k] + 0.5 * dt * (k1 + f(k + 1, xp))
        z = C[j] @ X[k] + D[j] @ w[k]
        ez += dt * float(z @ z)
        ew += dt * float(w[k] @ w[k])
        if not np.all(np.isfinite(X[k + 1])) or np.abs(X[k + 1]).max() > 1e150:
            return math.inf
    return math.sqrt(ez / ew) if ew > 0 else 0.0


def check(system, cert, seed: int = 0) -> dict:
    """The three checks of one certificate: verify, H∞ norm ratio, simulated-gain ratio."""
    import jax.numpy as jnp

    from jaxdelay._system import ClosedLoop, closed_loop_batch
    from jaxdelay.batched import delay_profile, switching_schedule
    from jaxdelay.verification import verify

    plant, F = cert.plant(system), cert.gain()
    exact = verify(system, cert, interior_samples=0).certified
    cl = closed_loop_batch(plant, F)                       # (N, rows, cols)
    if len(cl) > 5:  # a delayed measurement: z's x(t − h) part must be zero for these checks (random_plant: D_u = 0)
        if np.any(np.asarray(cl[5])):
            raise ValueError("delayed measurement with D_u ≠ 0: the batched checks model z = C x + D w only")
        cl = ClosedLoop(*cl[:5])
    if plant.n > PAD_N or plant.q > PAD_Q or plant.r > PAD_R or plant.n_vertices > PAD_V or cert.h_max > H_BUFFER:
        raise ValueError("case larger than the campaign's padding")
    mats = [jnp.asarray(M) for M in _pad_loops(cl)]
    norms = np.asarray(_norms_fn()(*mats, jnp.linspace(0.0, cert.h_max, N_DELAYS)))
    norm_ratio = float(np.max(norms)) / cert.gamma
    steps = int(round(SIM_T / SIM_DT))
    rate = cert.d if cert.uses_rate_bound else None
    h = jnp.asarray(delay_profile("sawtooth", cert.h_max, rate, steps, SIM_DT, seed))
    vtx = jnp.asarray(switching_schedule(plant.n_vertices, steps, SIM_DT, 1.0))
    per_step = [jnp.take(M, vtx, axis=0) for M in mats]   # (steps, rows, cols)
    w0 = jnp.asarray(np.random.default_rng(seed).normal(size=(steps, PAD_Q)))
    sim_ratio = float(_sim_fn(steps)(per_step, h, w0)) / cert.gamma
    out = {"exact": exact, "norm_ratio": norm_ratio, "sim_ratio": sim_ratio, "sim_note": None}
    if not math.isfinite(sim_ratio):
        # Heun at SIM_DT can diverge on a stiff loop: simulate again at SIM_DT/FINE (NumPy, one
        # disturbance). Bounded there: the divergence was the integrator's, and the fine run's
        # ratio (a weaker lower bound: no power iteration) is what is checked; diverging there too
        # counts as false.
        k = fine_factor(_fastest_mode(system, cert))
        fine = _fine_ratio(cl, np.asarray(vtx), cert.h_max, rate, np.asarray(w0), seed, k) / cert.gamma
        out["sim_note"] = (f"diverged at dt = {SIM_DT:g} (stiff loop); at dt = {SIM_DT / k:.3g} "
                           + ("also diverged" if not math.isfinite(fine) else f"bounded, ratio {fine:.4g} (one disturbance)"))
        out["sim_ratio"] = sim_ratio = fine
        out["inconclusive_at_dt"] = True
    out["false"] = (not exact) or not (norm_ratio <= 1 + NORM_TOL) or not (sim_ratio <= 1 + SIM_TOL)
    return out


def _dof_controller(F, rng, nc: int = 1):
    from jaxdelay.types import Controller  # noqa: F401 - the dict form is what analyze takes

    m, p = F.shape
    return {"kind": "dof", "nc": nc, "Ac": -rng.uniform(0.5, 3.0) * np.eye(nc), "Bc": 0.1 * rng.normal(size=(nc, p)),
            "Cc": 0.1 * rng.normal(size=(m, nc)), "Dc": F}


def campaign(count: int, seed: int = 0, design_every: int = 5, design_count: int | None = None, log=None,
             start: int = 0, loop: bool = False, only=None, design_max_iter: int = 10,
             design_seconds: float | None = None, design_kinds: str = "all") -> dict:
    """Run ``count`` fixed-gain cases, plants ``start … start + count − 1`` (and designs on every
    ``design_every``-th plant, at most ``design_count``); returns the tallies per kind (``fixed``,
    ``design``) and the false cases. Disjoint ``start`` ranges split one campaign over processes
    (``tools/soundness_campaign.py``) with the same cases as one run. ``loop``: plants with a delay in the loop
    (:func:`random_plant`; a delayed measurement and a delayed input alternate in pairs, n ≤ 6 for SOF, ≤ 5 for
    DOF so that the augmented loop fits the padding). ``only``: the condition families used (default every
    registered one). ``design_max_iter`` caps each design's descent iterations, ``design_seconds`` its wall time
    (checked at each progress report of the design: a design stopped there counts as tried and not certified, and
    is tallied in ``timed_out``); ``design_kinds="dof"`` designs on the DOF plants only."""
    from jaxdelay.lmi.analysis import analyze

    if only is not None:
        from jaxdelay.errors import InputError
        from jaxdelay.lmi.conditions import families

        unknown = sorted(set(only) - set(families()))
        if unknown:
            raise InputError(f"unknown condition famil{'ies' if len(unknown) > 1 else 'y'} {', '.join(unknown)}; "
                             f"expected some of {', '.join(sorted(families()))}", field="--conditions")

    tallies = {k: {"tried": 0, "certified": 0, "false": 0, "max_norm_ratio": 0.0, "max_sim_ratio": 0.0, "wall_s": 0.0,
                   "covered": set(), "fine_dt": 0, "errors": 0, "timed_out": 0} for k in ("fixed", "design")}
    falses, errors = [], []
    designs = 0
    for i in range(start, start + count):
        rng = np.random.default_rng(10_000 + seed + i)
        dof = bool(i % 2)
        if loop:
            system, F0, desc = random_plant(seed + i, ("Cyh", "Buh")[(i // 2) % 2], n_max=5 if dof else 6)
        else:
            system, F0, desc = random_plant(seed + i)
        d = None if rng.random() < 0.4 else float(rng.uniform(0.0, 0.9))
        h = float(rng.uniform(0.05, 1.5))
        conds = conditions(dof, d, only)
        cond = conds[(i // 2) % len(conds)]
        t0 = time.perf_counter()
        ctrl = _dof_controller(F0, rng) if dof else F0
        r = _guarded(lambda: analyze(system, ctrl, h, d, condition=cond), tallies["fixed"], errors,
                     (i, desc, "fixed", cond.name, h, d))
        _tally(tallies["fixed"], system, getattr(r, "certificate", None), f"{cond.name}/{'dof' if dof else 'sof'}", falses,
               (i, desc, "fixed", cond.name, h, d), time.perf_counter() - t0)
        if design_every and i % design_every == 0 and (design_count is None or designs < design_count) and \
                (design_kinds != "dof" or dof):
            designs += 1
            k = i // max(design_every, 1)                       # the k-th design of the whole campaign
            dcond = conds[(k // 2) % len(conds)]                # designs cycle through the families too
            dynamics = dof and k % 4 in (1, 2)                  # and some DOF designs use their dynamics
            t0 = time.perf_counter()
            dr = _guarded(lambda: _design(system, h, d, dof, getattr(r, "certificate", None), dcond, dynamics,
                                          design_max_iter, design_seconds),
                          tallies["design"], errors, (i, desc, "design", dcond.name, h, d, dynamics))
            if dr is _TIMED_OUT:
                tallies["design"]["timed_out"] += 1
                dr = None
            _tally(tallies["design"], system, dr.certificate if dr is not None and dr.certified else None,
                   f"{dcond.name}/{'dof' if dof else 'sof'}{'+dynamics' if dynamics else ''}", falses,
                   (i, desc, "design", dcond.name, h, d), time.perf_counter() - t0)
        if log:
            log(f"  plant {i + 1}/{start + count}: {desc}; " + line(tallies["fixed"], "fixed") + "; " + line(tallies["design"], "design"))
    return {"tallies": tallies, "false_cases": falses, "errors": errors}


def _guarded(fn, t, errors, where):
    """Run one analysis or design; an exception is a finding (counted and kept), not the campaign's end."""
    import traceback
    try:
        return fn()
    except Exception as e:  # noqa: BLE001
        t["errors"] += 1
        errors.append({"case": where, "error": f"{e.__class__.__name__}: {e}", "traceback": traceback.format_exc()[-3000:]})
        return None


class _TimeUp(Exception):
    """Raised from a design's progress callback once its time allowance is spent."""


_TIMED_OUT = object()  # what _design returns for a design stopped by its time allowance


def _design(system, h, d, dof, warm, condition, dynamics=False, max_iter: int = 10, seconds: float | None = None):
    """A design under ``condition``, warm-started from the fixed-gain certificate (without the
    random start search) when that one is of the same condition, to keep it cheap; DOF designs
    with ``dynamics`` also run the dynamics-started design. With ``seconds``, the design is stopped at
    its first progress report after that time (``_TIMED_OUT``: no certificate is taken from it)."""
    from jaxdelay.errors import InputError
    from jaxdelay.synthesis import design

    kw = {"controller": "dof" if dof else "sof", "nc": 1 if dof else None, "starts": 1, "max_iter": int(max_iter),
          "condition": condition, "dynamics": bool(dynamics and dof)}  # design() refuses dynamics for SOF
    if warm is not None and warm.condition == condition.name:
        kw.update(warm_start=warm, explore=False)
    if seconds is not None:
        end = time.perf_counter() + float(seconds)

        def progress(_):
            if time.perf_counter() > end:
                raise _TimeUp
        kw["progress"] = progress
    try:
        return design(system, h, d, **kw)
    except InputError:
        return None
    except _TimeUp:
        return _TIMED_OUT


def _tally(t, system, cert, label, falses, where, wall):
    t["tried"] += 1
    t["wall_s"] += wall
    t["covered"].add(label)
    if cert is None:
        return
    t["certified"] += 1
    c = check(system, cert)
    t["max_norm_ratio"] = max(t["max_norm_ratio"], c["norm_ratio"])
    t["max_sim_ratio"] = max(t["max_sim_ratio"], c["sim_ratio"])
    t["fine_dt"] += bool(c.get("inconclusive_at_dt"))
    if c["false"]:
        t["false"] += 1
        falses.append({"case": where, **c, "gamma": cert.gamma, "fastest_mode": _fastest_mode(system, cert),
                       "certificate": cert.to_dict()})  # kept, so that a flagged case can be examined again


def _fastest_mode(system, cert) -> float:
    """max |λ(A_c)| over the vertices: how stiff the loop is for the simulation's explicit steps."""
    from jaxdelay._system import closed_loop_batch
    A = np.asarray(closed_loop_batch(cert.plant(system), cert.gain())[0])
    return float(max(np.abs(np.linalg.eigvals(a)).max() for a in A))


def line(t, kind) -> str:
    return (f"{kind}: tried {t['tried']}, certified {t['certified']}, false {t['false']}, "
            + (f"errors {t['errors']}, " if t.get("errors") else "")
            + (f"stopped at the time allowance {t['timed_out']}, " if t.get("timed_out") else "") + "max norm/γ "
            f"{t['max_norm_ratio']:.4g}, max sim/γ {t['max_sim_ratio']:.4g}"
            + (f" ({t['fine_dt']} simulated again at a finer step: stiff)" if t.get("fine_dt") else "") + f", {t['wall_s']:.1f} s")


def run(sizes, quick, count: int | None = None):
    """Rows of the bench table: one per kind (fixed gains, designs); ``size`` is the number tried."""
    import sys

    n = count or (QUICK_COUNT if quick else DEFAULT_COUNT)
    t0 = time.perf_counter()
    res = campaign(n, design_every=5, log=lambda s: print(s, file=sys.stderr))
    wall = time.perf_counter() - t0
    for kind, t in res["tallies"].items():
        yield {"function": f"soundness {kind}", "size": t["tried"], "jax_s": t["wall_s"] or None,
               "tried": t["tried"], "certified": t["certified"], "false": t["false"],
               "max_norm_ratio": t["max_norm_ratio"], "max_sim_ratio": t["max_sim_ratio"], "campaign_wall_s": wall,
               "covered": sorted(t["covered"]), "false_cases": [f for f in res["false_cases"] if f["case"][2] == kind],
               "errors": [e for e in res["errors"] if e["case"][2] == kind],
               "note": line(t, kind) + f"; covered {', '.join(sorted(t['covered']))}"}
