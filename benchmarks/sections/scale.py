"""Bench section ``scale`` (issue 28): the fixed-gain analysis SDP at plant orders up to 32, a 10-column sweep
and the default SOF design, each against the same work stated in cvxpy and solved by Clarabel in the same run.

Rows ``analysis <condition>`` (plant order n in ``size``): ``jax s`` is the wall time of the package's
``analyze`` (the solver the size rule picks, :func:`jaxdelay.lmi._solvers.lead_solver`, on conic data, and
the exact verifier; ``solver_s`` the solvers' own seconds), ``loop s`` the baseline a user would write: the same
SDP stated in cvxpy (``AnalysisProblem.problem``) solved by Clarabel through cvxpy, its point then verified the
same way; ``loop/jax`` the ratio. Above :data:`BASELINE_MAX_N` (where that solve takes over 20 minutes here) and
up to :data:`CAPPED_BASELINE_MAX_N`, the baseline is Clarabel stopped after :data:`BASELINE_CAP_ITERATIONS`
iterations: ``loop s`` is then None and the row compares seconds per interior-point iteration (its solver's
own seconds over its iterations, both sides), labelled as capped, never as a full time. Extra keys: the solver
and its iterations, the peak resident memory of each over the start of its solve (MiB, sampled), γ of each and
whether the exact verifier accepted it. Rows ``growth`` fit time ∝ n^k by least squares on log–log over the
orders 8…24 present (``jax s``/``loop s`` hold k).

Rows ``sweep <condition> (10 columns)`` (orders ≤ :data:`SWEEP_MAX_N`): what ``jaxdelay sweep`` does for a
fixed gain at that order: :func:`jaxdelay.sweep.run_sweep` (serial, in this process, after an untimed first
call of its screens for the shape) of the zero gain over :data:`SWEEP_COLUMNS` h_max columns 0.12…0.3 and the
γ values :data:`SWEEP_GAMMAS` (one ``analyze`` per column that the screen leaves, then the monotone pass),
against the same 10 SDPs in cvxpy on Clarabel in a loop; certified grid points (package) and certified columns
(baseline). Above :data:`SWEEP_BASELINE_MAX_N` the baseline is one column capped as above (per iteration).

Rows ``design SOF`` (n = 8 and 16 unless ``--sizes`` says otherwise): the default design (``Descent()``,
after the untimed compilation of its screens for the shape) with the size rule, against the same design with
``JAXDELAY_SDP_SOLVER=clarabel`` in a child process stopped after ``$JAXDELAY_BENCH_DESIGN_CAP_S`` seconds
(default 900; then its last descent γ, float-checked and not certified, is what it is compared with).

Orders: ``--quick`` 4, 8; default 4, 8, 12, 16; ``--sizes 4,8,12,16,24`` (plant orders, every value ≤ 64) runs
those; Wirtinger up to :data:`WIRTINGER_MAX_N` (its SDPs grow as ~n^6). ``$JAXDELAY_BENCH_SCALE_PARTS``: a
comma list of ``paper``, ``design``, ``sweep`` (under both conditions), ``wirtinger`` (default all).
``$JAXDELAY_BENCH_ROWS``: a file that receives each row as a JSON line as it comes. Run it alone:
``jaxdelay bench --section scale --sizes 4,8,12,16,24``.
"""
from __future__ import annotations

import math
import os
import threading
import time

import numpy as np

TITLE = ("SDP scale (issue 28): analysis at n = 4…32, a 10-column sweep and the default SOF design at n = 8, 16, "
         "the package's solver choice vs Clarabel")


def scale_plant(n: int, condition: str = "paper", seed: int = 0):
    """(plant, F, h_max, Condition): a random 2-vertex plant of order n (one input, two measurements,
    q = r = 1), open-loop stable with margin 1 and a delayed term of norm ~0.3, the zero gain and
    h_max = 0.3: an analysis far inside the feasible set, so that solvers are compared on speed."""
    from jaxdelay._system import make_system
    from jaxdelay.lmi.conditions import get_condition

    rng = np.random.default_rng(seed)
    verts = []
    for _ in range(2):
        A = rng.normal(size=(n, n)) / np.sqrt(n)
        A -= (np.linalg.eigvals(A).real.max() + 1.0) * np.eye(n)
        verts.append({"A": A, "Ah": 0.3 * rng.normal(size=(n, n)) / np.sqrt(n)})
    plant = make_system(Bw=rng.normal(size=(n, 1)), Bu=rng.normal(size=(n, 1)), Cz=rng.normal(size=(1, n)) / np.sqrt(n),
                        Cy=rng.normal(size=(2, n)), vertices=verts, **verts[0])
    cond = get_condition(None if condition == "paper" else condition, dof=False, d=None)
    return plant, np.zeros((1, 2)), 0.3, cond


def analysis_data(plant, F, h_max, cond, eps=None):
    """(FixedGainData, ConicData) of the fixed-gain SDP, as the package states it."""
    from jaxdelay.lmi._builders import EPS
    from jaxdelay.lmi._conic import FixedGainData
    from jaxdelay.lmi.conditions import NUMPY

    fg = FixedGainData(plant, cond, EPS if eps is None else eps)
    return fg, fg.data(F, cond.coefficients(h_max, None, NUMPY))


def verify_point(plant, F, h_max, cond, fg, x):
    """(verified, γ) of the solver's coordinates ``x`` through the package's certify step."""
    from jaxdelay.certificate import sof_controller
    from jaxdelay.lmi._certify import certify_values

    if x is None:
        return False, None
    mats, g2 = fg.unpack(x)
    cert, _, _ = certify_values(plant, sof_controller(F), dict(mats, gamma2=g2), h_max, None, None, cond)
    return cert is not None, None if cert is None else cert.gamma


class PeakRSS:
    """Peak resident memory over the start of a ``with`` block, sampled every 5 ms from /proc (native
    solvers allocate outside Python's tracemalloc)."""

    def __enter__(self):
        self.base = self.peak_abs = _rss()
        self._stop = threading.Event()
        self._t = threading.Thread(target=self._watch, daemon=True)
        self._t.start()
        return self

    def _watch(self):
        while not self._stop.wait(0.005):
            self.peak_abs = max(self.peak_abs, _rss())

    def __exit__(self, *exc):
        self._stop.set()
        self._t.join()
        self.peak_abs = max(self.peak_abs, _rss())
        self.peak = self.peak_abs - self.base
        return False


def _rss() -> int:
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    except OSError:
        return 0


# Wirtinger's SDPs grow as ~n^6: at 16, 1825 unknowns and four blocks of order 98, 45 s for the package's analyze
# here (data, 27 CVXOPT iterations at 0.50 s with the structured KKT solver, verification; 951 MiB peak RSS);
# at 24 (run only when --sizes asks) 640 MiB of CVXOPT's normal matrices
WIRTINGER_MAX_N = 24
BASELINE_MAX_N = {"paper": 32, "wirtinger": 12}   # beyond, the baseline's Clarabel solve takes over 20 minutes here
# Above BASELINE_MAX_N and up to here, the baseline is Clarabel stopped after BASELINE_CAP_ITERATIONS iterations and
# reported per iteration, with its cap (never as a full time); beyond, one of its iterations takes over 20 minutes here
CAPPED_BASELINE_MAX_N = {"paper": 32, "wirtinger": 16}
BASELINE_CAP_ITERATIONS = 2
DESIGN_ORDERS = (8, 16)


def _orders(sizes, quick):
    if sizes and max(sizes) <= 64:
        return sorted(set(int(n) for n in sizes))
    return [4, 8] if quick else [4, 8, 12, 16]


def _baseline(plant, F, h_max, cond, max_iter=None):
    """(wall s, status, γ certified or None, peak bytes, γ solver, Clarabel's own s, its iterations) of the cvxpy
    statement solved by Clarabel (the wall time is cvxpy's solve: canonicalisation and Clarabel, not the
    verification after it); ``max_iter`` stops Clarabel after that many iterations (a capped baseline: its point
    is not verified, its γ is None)."""
    import cvxpy as cp

    from jaxdelay.certificate import sof_controller
    from jaxdelay.lmi._builders import AnalysisProblem
    from jaxdelay.lmi._certify import certify_values

    prob = AnalysisProblem(plant, cond)
    kw = {} if max_iter is None else {"max_iter": int(max_iter)}
    iters = None
    with PeakRSS() as mem:
        t0 = time.perf_counter()
        problem = prob._loaded(F, h_max, None)
        try:
            problem.solve(solver=cp.CLARABEL, **kw)
            status = problem.status
            solver_s, iters = problem.solver_stats.solve_time, problem.solver_stats.num_iters
        except cp.error.SolverError as e:
            status, solver_s = f"solver_error: {str(e)[:60]}", None
        wall = time.perf_counter() - t0
    if max_iter is not None:
        return wall, f"stopped after {iters} iterations (cap {max_iter})", None, mem.peak, None, solver_s, iters
    vals = prob._read(F).values()
    cert = None
    if vals.get("gamma2") is not None:
        cert = certify_values(plant, sof_controller(F), vals, h_max, None, None, cond)[0]
    g = vals.get("gamma2")
    return (wall, status, None if cert is None else cert.gamma, mem.peak, None if g is None else float(np.sqrt(max(g, 0))),
            solver_s, iters)


_CAPPED = {}   # (n, condition, h_max) -> a capped baseline already run (the sweep's top column is the analysis SDP)


def _capped_baseline(n, condition, plant, F, h_max, cond):
    key = (n, condition, float(h_max))
    if key not in _CAPPED:
        _CAPPED[key] = _baseline(plant, F, h_max, cond, BASELINE_CAP_ITERATIONS)
    return _CAPPED[key]


def _per_iteration(solver_s, iterations):
    return solver_s / iterations if solver_s and iterations else None


def _analysis_rows(orders, condition):
    from jaxdelay.lmi.analysis import analyze

    for n in orders:
        plant, F, h_max, cond = scale_plant(n, condition)
        with PeakRSS() as mem:
            t0 = time.perf_counter()
            r = analyze(plant, F, h_max, condition=cond)
            wall = time.perf_counter() - t0
        lead = r.attempts[0] if r.attempts else None
        capped = None
        if n <= BASELINE_MAX_N[condition]:
            bw, bstatus, bgamma, bpeak, bg_solver, bsolver_s, bits = _baseline(plant, F, h_max, cond)
        elif n <= CAPPED_BASELINE_MAX_N[condition]:
            capped = BASELINE_CAP_ITERATIONS
            bw, bstatus, bgamma, bpeak, bg_solver, bsolver_s, bits = _capped_baseline(n, condition, plant, F, h_max,
                                                                                      cond)
        else:
            bw, bstatus, bgamma, bpeak, bg_solver, bsolver_s, bits = (None, "not run (over CAPPED_BASELINE_MAX_N)",
                                                                      None, 0, None, None, None)
        solver_s = sum(a.solve_time for a in r.attempts if math.isfinite(a.solve_time))
        it_s = _per_iteration(lead.solve_time if lead else None, lead.iterations if lead else None)
        bit_s = _per_iteration(bsolver_s, bits)
        row = {"function": f"analysis {condition}", "size": n, "jax_s": wall, "loop_s": None if capped else bw,
               "solver": lead.solver if lead else None, "iterations": lead.iterations if lead else None,
               "solves": len(r.attempts), "solver_s": solver_s, "baseline_solver_s": bsolver_s,
               "baseline_iterations": bits, "per_iteration_s": it_s, "baseline_per_iteration_s": bit_s,
               "baseline_capped_iterations": capped, "baseline_capped_wall_s": bw if capped else None,
               "peak_MiB": mem.peak / 2 ** 20, "baseline_peak_MiB": bpeak / 2 ** 20,
               "certified": r.certified, "gamma": r.gamma, "baseline_status": bstatus, "baseline_gamma": bgamma,
               "baseline_gamma_solver": bg_solver,
               "note": _note(lead, r, mem.peak, bw, bstatus, bgamma, bpeak) + f"; solver s {solver_s:.3g}"
                       + ("" if bsolver_s is None else f" vs {bsolver_s:.3g}")
                       + ("" if not (it_s and bit_s) else
                          f"; per iteration {it_s:.3g} s vs Clarabel's {bit_s:.3g} s ({bit_s / it_s:.1f}×"
                          + (f", Clarabel capped at {capped} iterations)" if capped else ")"))}
        yield row


def _note(lead, r, peak, bw, bstatus, bgamma, bpeak) -> str:
    cert = lambda g: f"certified γ {g:.6g}" if g else "NOT certified"
    out = f"{lead.solver if lead else '-'} {lead.iterations if lead else '-'} it, {cert(r.gamma)}, {peak / 2 ** 20:.0f} MiB"
    if bw is None:
        return out + f"; baseline {bstatus}"
    if bstatus.startswith("stopped"):
        return out + f"; baseline Clarabel/cvxpy {bstatus}: a per-iteration figure, not a full solve, {bpeak / 2 ** 20:.0f} MiB"
    return out + f"; baseline Clarabel/cvxpy {bstatus}, {cert(bgamma)}, {bpeak / 2 ** 20:.0f} MiB"

def growth(rows, lo=8, hi=24):
    """(k_package, k_baseline): slopes of log time on log n over the rows with lo ≤ n ≤ hi (None below 2 orders)."""
    pts = [r for r in rows if lo <= r["size"] <= hi and r["jax_s"] and r["loop_s"]]
    if len(pts) < 2:
        return None, None
    x = np.log([r["size"] for r in pts])
    fit = lambda key: float(np.polyfit(x, np.log([r[key] for r in pts]), 1)[0])
    return fit("jax_s"), fit("loop_s")


SWEEP_COLUMNS = 10
SWEEP_GAMMAS = (0.5, 1.0, 2.0)
SWEEP_SPAN = 0.6   # h_max from 0.4·h to h (0.12…0.3): below, Wirtinger's columns on Clarabel end inaccurate and
                   # analyze's chain re-solves them up to 14 times (n = 4, h_max = 0.03: 27 s against 1.4 s at 0.3)
# the sweep's baseline runs its 10 SDPs up to here (paper n = 16: ~42 s each; Wirtinger n = 12: over 2 min each);
# beyond, one column's Clarabel capped at BASELINE_CAP_ITERATIONS iterations, reported per iteration
SWEEP_BASELINE_MAX_N = {"paper": 16, "wirtinger": 8}
SWEEP_MAX_N = 16   # the sweep's orders (its Wirtinger columns at 24 take minutes each)


def _sweep_rows(orders, condition):
    """The package's ``run_sweep`` of the order-n plant's zero gain over ``SWEEP_COLUMNS`` h_max columns against
    the same SDPs stated in cvxpy and solved by Clarabel in a loop."""
    import tempfile

    from jaxdelay._system import system_to_toml
    from jaxdelay.sweep import run_sweep, spec_from_dict
    from jaxdelay.sweep.screens import screen_grid

    for n in orders:
        plant, F, h_top, cond = scale_plant(n, condition)
        hs = [h_top * (1 - SWEEP_SPAN * i / (SWEEP_COLUMNS - 1)) for i in reversed(range(SWEEP_COLUMNS))]
        with tempfile.TemporaryDirectory() as tmp:
            with open(os.path.join(tmp, "plant.toml"), "w") as f:
                f.write(system_to_toml(plant))
            spec = spec_from_dict({"name": f"scale{n}", "system": "plant.toml", "controller": "sof",
                                   "gain": F.tolist(), "condition": "corollary1" if condition == "paper" else condition,
                                   "grid": {"h_max": hs, "gamma": list(SWEEP_GAMMAS)}}, "<scale sweep>", base=tmp)
            t0 = time.perf_counter()
            screen_grid(spec)   # untimed: the screens' compilation for this shape (a first run's cost)
            warm = time.perf_counter() - t0
            with PeakRSS() as mem:
                t0 = time.perf_counter()
                summary = run_sweep(spec, os.path.join(tmp, "out"), workers=1, progress=False, plot=False)
                wall = time.perf_counter() - t0
        counts = summary.counts
        capped = None if n <= SWEEP_BASELINE_MAX_N[condition] else BASELINE_CAP_ITERATIONS
        base = []
        peak = 0
        for h in (hs if capped is None else hs[-1:]):
            b = _baseline(plant, F, h, cond) if capped is None else _capped_baseline(n, condition, plant, F, h, cond)
            base.append(b)
            peak = max(peak, b[3])
        bwall = sum(b[0] for b in base)   # cvxpy's solves (canonicalisation and Clarabel), the verifications apart
        bsolver = sum(b[5] or 0 for b in base)
        bits = sum(b[6] or 0 for b in base)
        bcert = sum(b[2] is not None for b in base) if capped is None else None
        bit_s = _per_iteration(bsolver, bits)
        if capped is None:
            base_note = (f"baseline: {len(base)} cvxpy/Clarabel solves in a loop, {bcert} of {len(base)} columns "
                         f"certified, {peak / 2 ** 20:.0f} MiB")
        else:
            base_note = (f"baseline: one column (h_max = {hs[-1]:.3g}) on Clarabel stopped after {bits} iterations "
                         f"(cap {capped}): {bit_s:.3g} s an iteration, a per-iteration figure, not a sweep time, "
                         f"{peak / 2 ** 20:.0f} MiB")
        yield {"function": f"sweep {condition} ({SWEEP_COLUMNS} columns)", "size": n, "jax_s": wall,
               "loop_s": bwall if capped is None else None, "solves": summary.sdp_solves,
               "sdp_columns": summary.sdp_columns, "screened_points": summary.screened_points,
               "points": summary.n_points, "counts": counts, "certified": counts.get("certified", 0),
               "baseline_certified_columns": bcert, "baseline_solver_s": bsolver, "baseline_iterations": bits,
               "baseline_per_iteration_s": bit_s, "baseline_capped_iterations": capped,
               "baseline_capped_wall_s": bwall if capped else None,
               "peak_MiB": mem.peak / 2 ** 20, "baseline_peak_MiB": peak / 2 ** 20,
               "note": f"run_sweep (serial, in this process): {summary.n_points} points, {counts.get('certified', 0)} "
                       f"certified, {counts.get('infeasible', 0)} infeasible, {counts.get('not_certified', 0)} "
                       f"not certified, {counts.get('error', 0)} error; {summary.sdp_columns} SDP columns, "
                       f"{summary.sdp_solves} solver calls, {summary.screened_points} points by the screen, "
                       f"monotone pass {summary.monotone}, {mem.peak / 2 ** 20:.0f} MiB (screens' first call "
                       f"{warm:.3g} s, untimed); " + base_note}


DESIGN_CAP_SETTING = "JAXDELAY_BENCH_DESIGN_CAP_S"   # seconds the Clarabel design baseline may run (default 900)
PARTS_SETTING = "JAXDELAY_BENCH_SCALE_PARTS"       # comma list of PARTS (default: all)
PARTS = ("paper", "design", "sweep", "wirtinger")


def _design_problem(n):
    import jaxdelay as jd

    plant, _, h_max, _ = scale_plant(n, "paper")
    return plant, h_max, jd.Problem(plant, jd.Static(), jd.DelayBounds(h_max=h_max))


def design_child(n: int, out: str) -> None:
    """The design baseline, run in a child process: the default design of the order-n plant with every SDP on
    Clarabel (``JAXDELAY_SDP_SOLVER=clarabel``), each descent iteration's γ (float-checked by the descent, not
    certified) and at the end the certified γ appended to the file ``out`` as JSON lines, so that a parent that
    stops it at its cap still reads how far it got."""
    import json

    import jax

    jax.config.update("jax_enable_x64", True)
    import jaxdelay as jd

    os.environ["JAXDELAY_SDP_SOLVER"] = "clarabel"
    _, _, problem = _design_problem(n)
    t0 = time.perf_counter()

    def put(**row):
        with open(out, "a") as f:
            f.write(json.dumps(dict(row, t=time.perf_counter() - t0)) + "\n")

    r = jd.design(problem, method=jd.Descent(progress=lambda e: put(iteration=e["iteration"], gamma=e["gamma"])))
    put(done=True, certified=r.certified, gamma=r.gamma if r.certified else None, iterations=r.iterations)


def _design_baseline(n, cap):
    """(wall s or None when capped, certified γ or None, last descent γ, its iteration, peak MiB) of
    :func:`design_child` in a child process stopped after ``cap`` seconds."""
    import json
    import subprocess
    import sys
    import tempfile

    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, "rows.jsonl")
        code = f"from benchmarks.sections.scale import design_child; design_child({int(n)}, {out!r})"
        t0 = time.perf_counter()
        child = subprocess.Popen([sys.executable, "-c", code], cwd=root, stdout=subprocess.DEVNULL,
                                 stderr=subprocess.DEVNULL)
        peak = 0
        while child.poll() is None and time.perf_counter() - t0 < cap:
            peak = max(peak, _rss_of(child.pid))
            time.sleep(0.5)
        capped = child.poll() is None
        if capped:
            child.kill()
        child.wait()
        wall = time.perf_counter() - t0
        rows = [json.loads(x) for x in open(out)] if os.path.exists(out) else []
    done = [r for r in rows if r.get("done")]
    steps = [r for r in rows if "iteration" in r]
    last = steps[-1] if steps else {}
    cert = done[0]["gamma"] if done else None
    return (None if capped or not done else wall), cert, last.get("gamma"), last.get("iteration"), peak / 2 ** 20


def _rss_of(pid) -> int:
    try:
        with open(f"/proc/{pid}/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    except OSError:
        return 0


def _design_rows(orders):
    """The default design (``jd.Descent()``) of each order's plant with the size rule, against the same design on
    Clarabel in a child process capped at ``$JAXDELAY_BENCH_DESIGN_CAP_S`` seconds (default 900)."""
    import jaxdelay as jd
    from jaxdelay.batched import warm_gain_search

    cap = float(os.environ.get(DESIGN_CAP_SETTING, "900"))
    for n in orders:
        plant, h_max, problem = _design_problem(n)
        warm_gain_search(plant, h_max)   # untimed: the screens' compilation for this shape (a first run's cost)
        with PeakRSS() as mem:
            t0 = time.perf_counter()
            r = jd.design(problem, method=jd.Descent())
            wall = time.perf_counter() - t0
        bw, bgamma, blast, bit, bpeak = _design_baseline(n, cap)
        stop = (r.convergence or {}).get("stop")
        g = f"γ {r.gamma:.6g} certified" if r.certified else "not certified"
        if bw is not None:
            base = f"Clarabel: γ {bgamma:.6g} certified" if bgamma else "Clarabel: not certified"
        else:
            base = (f"Clarabel: stopped at the cap of {cap:.0f} s at iteration {bit}, descent γ {blast:.6g} "
                    f"(float-checked, not certified)" if blast else
                    f"Clarabel: no descent iteration within the cap of {cap:.0f} s (still certifying starts)")
        base += f", {bpeak:.0f} MiB"
        gap = None
        ref = bgamma if bgamma else blast
        if r.certified and ref:
            gap = r.gamma / ref - 1
        yield {"function": "design SOF paper (default)", "size": n, "jax_s": wall, "loop_s": bw,
               "certified": r.certified, "gamma": r.gamma if r.certified else None, "baseline_gamma": bgamma,
               "baseline_capped_s": None if bw is not None else cap, "baseline_last_gamma": blast,
               "baseline_last_iteration": bit, "gamma_gap": gap, "iterations": r.iterations,
               "solves": getattr(r.solves, "sdp", None), "stop": str(stop) if stop else None,
               "peak_MiB": mem.peak / 2 ** 20, "baseline_peak_MiB": bpeak,
               "note": f"size rule: {g}, {r.iterations} it, {getattr(r.solves, 'sdp', '?')} SDPs, stop {stop}, "
                       f"{mem.peak / 2 ** 20:.0f} MiB; {base}"
                       + ("" if gap is None else
                          f"; γ / Clarabel's {'certified' if bgamma else 'last'} γ − 1 = {gap:+.2e}")}


def _logged(rows):
    """The rows, each also appended as a JSON line to ``$JAXDELAY_BENCH_ROWS`` when set (a long run's rows survive
    its interruption)."""
    import json

    path = os.environ.get("JAXDELAY_BENCH_ROWS")
    for row in rows:
        if path:
            with open(path, "a") as f:
                f.write(json.dumps(row, default=str) + "\n")
        yield row


def run(sizes, quick):
    yield from _logged(_run(sizes, quick))


def _parts() -> set:
    v = os.environ.get(PARTS_SETTING, "").strip()
    parts = {x.strip() for x in v.split(",") if x.strip()} if v else set(PARTS)
    bad = parts - set(PARTS)
    if bad:
        raise ValueError(f"{PARTS_SETTING}: unknown part(s) {sorted(bad)} ({', '.join(PARTS)})")
    return parts


def _run(sizes, quick):
    orders = _orders(sizes, quick)
    parts = _parts()
    explicit = bool(sizes) and max(sizes) <= 64
    design = [n for n in orders if n in DESIGN_ORDERS] if explicit else ([8] if quick else [8, 16])
    for condition, cap in (("paper", None), ("wirtinger", WIRTINGER_MAX_N)):
        rows = []
        if condition in parts:
            for row in _analysis_rows([n for n in orders if cap is None or n <= cap], condition):
                rows.append(row)
                yield row
        kp, kb = growth(rows)
        if kp is not None:
            span = [r["size"] for r in rows if 8 <= r["size"] <= 24]
            yield {"function": f"growth exponent {condition}", "size": f"{min(span)}-{max(span)}", "jax_s": kp,
                   "loop_s": kb, "loop_ratio": None, "note": f"time ∝ n^k fitted on n = {span}: package k = {kp:.2f}, "
                                                             f"baseline k = {kb:.2f} (jax s / loop s hold k)"}
        if condition == "paper" and "design" in parts:   # the designs before Wirtinger's long rows
            yield from _design_rows(design)
        if "sweep" in parts:
            yield from _sweep_rows([n for n in orders if n <= (cap or math.inf) and n <= SWEEP_MAX_N], condition)


def markdown(rows) -> str:
    """The section's table: the package against the baseline, with solver seconds, iterations, memory and γ; a
    baseline capped at a few Clarabel iterations gives a per-iteration ratio, marked so, in place of a time ratio."""
    f = lambda x, spec=".3g": "-" if x is None else format(x, spec)
    out = ["| row | n | package s | its solver s | solver, iterations | peak MiB | baseline s | Clarabel s | "
           "peak MiB | s an iteration (package / Clarabel) | baseline / package | certified γ (package / baseline) |",
           "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        if r["function"].startswith("growth"):
            out.append(f"| {r['function']} | {r['size']} | k = {f(r['jax_s'], '.2f')} | | | | k = {f(r['loop_s'], '.2f')} "
                       f"| | | | | |")
            continue
        ratio = r["loop_s"] / r["jax_s"] if r.get("loop_s") and r.get("jax_s") else None
        ratio_s = f(ratio, ".1f")
        it, bit, cap = r.get("per_iteration_s"), r.get("baseline_per_iteration_s"), r.get("baseline_capped_iterations")
        if ratio is None and it and bit:
            ratio_s = f"{bit / it:.1f} an iteration (Clarabel capped at {cap} it.)"
        base_s = f(r.get("loop_s")) if not cap else f"capped: {f(r.get('baseline_capped_wall_s'))} for {cap} it."
        solver = "" if r.get("solver") is None else f"{r['solver']}, {r.get('iterations')}"
        gammas = (f"{f(r.get('gamma'), '.6g')} / {f(r.get('baseline_gamma'), '.6g')}" if "gamma" in r else
                  f"{r.get('certified')} points / {f(r.get('baseline_certified_columns'))} columns")
        out.append(f"| {r['function']} | {r['size']} | {f(r['jax_s'])} | {f(r.get('solver_s'))} | {solver} | "
                   f"{f(r.get('peak_MiB'), '.0f')} | {base_s} | {f(r.get('baseline_solver_s'))} | "
                   f"{f(r.get('baseline_peak_MiB'), '.0f') if r.get('baseline_solver_s') or r.get('loop_s') else '-'} | "
                   f"{f(it)} / {f(bit)} | {ratio_s} | {gammas} |")
    notes = [f"- {r['function']}, n = {r['size']}: {r['note']}" for r in rows
             if r["function"].startswith(("design", "sweep"))]
    out += [""] + notes if notes else []
    out += ["", "Package: `analyze` (the size rule's solver on conic data, then the exact verifier; its solver's own "
                "seconds apart), `design` with the size rule, or `run_sweep` (serial). Baseline: the same SDP stated "
                "in cvxpy, solved by Clarabel through cvxpy (its wall: canonicalisation and solve; its point verified "
                "after, untimed), the sweep's SDPs in a loop, or the same design with `JAXDELAY_SDP_SOLVER=clarabel`. "
                "A capped baseline (Clarabel stopped after a few iterations, its point not used) is a per-iteration "
                "figure, never a full time. Peak MiB: resident memory over the start of each, sampled every 5 ms. "
                "γ: certified by the exact verifier, `-` when not; sweep rows: certified grid points (package) and "
                "certified columns (baseline)."]
    return "\n".join(out)
