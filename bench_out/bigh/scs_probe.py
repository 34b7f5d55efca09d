"""Instrument SCS use inside designs: per solve_fixed_gain call, the rounds (solvers, certified)."""
import os, sys, json, time
os.environ.setdefault("PJRT_NPROC", "4"); os.environ.setdefault("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false")
import jax; jax.config.update("jax_enable_x64", True)
import jaxdelay.lmi._fixed_gain as fg, jaxdelay.lmi.analysis as an, jaxdelay.synthesis._design as dz
from jaxdelay.lmi import _solvers
from jaxdelay._system import load_system
from jaxdelay.synthesis import design

calls, cur = [], [None]
orig_sfg, orig_round, orig_cv, orig_solve = fg.solve_fixed_gain, fg._solve_round, fg.certify_values, _solvers.solve
scs = {"n": 0, "wall": 0.0, "status": {}, "objs": []}
def solve(problem, chain=None, **kw):
    st, att = orig_solve(problem, chain, **kw)
    for a in att:
        if a.solver.startswith("SCS"):
            scs["n"] += 1; scs["wall"] += a.wall_time; scs["status"][a.status] = scs["status"].get(a.status, 0) + 1
            scs["objs"].append(a.objective)
    return st, att
_solvers.solve = solve
def sfg(*a, **k):
    prev = cur[0]; cur[0] = []
    try:
        out = orig_sfg(*a, **k)
    finally:
        rec = cur[0]; cur[0] = prev
    calls.append({"rounds": rec, "cert": out.cert is not None, "cert_solver": None if out.cert is None else out.cert.extra.get("solver")})
    return out
def rnd(plant, condition, eps, T, F, h_max, d, chain):
    st, att, vals = orig_round(plant, condition, eps, T, F, h_max, d, chain)
    if cur[0] is not None:
        cur[0].append({"solvers": [x.solver + ":" + x.status for x in att], "last": att[-1].solver if att else None, "cert": None})
    return st, att, vals
def cv(*a, **k):
    out = orig_cv(*a, **k)
    if cur[0]:
        cur[0][-1]["cert"] = out[0] is not None
    return out
fg.solve_fixed_gain = an.solve_fixed_gain = dz.solve_fixed_gain = sfg
fg._solve_round, fg.certify_values = rnd, cv
# margin SDPs: the certificate's solver
orig_an_cv = an.certify_values
marg = {"scs_cert": 0, "n": 0}
def an_cv(*a, **k):
    out = orig_an_cv(*a, **k)
    ex = a[7] if len(a) > 7 else k.get("extra", {})
    marg["n"] += 1
    if out[0] is not None and isinstance(ex, dict) and ex.get("solver") == "SCS":
        marg["scs_cert"] += 1
    return out
an.certify_values = an_cv

if hasattr(dz, "_poor") and os.environ.get("PROBE_CONT") != "1":
    dz._poor = lambda *a, **k: (False, None)  # Task B comparison: no continuation in h
if os.environ.get("SCS_CAP"):
    _solvers.SOLVER_OPTIONS[_solvers.SCS_IF_NO_POINT] = {"eps": 1e-9, "max_iters": int(os.environ["SCS_CAP"])}
name, h, d, ctrl = sys.argv[1], float(sys.argv[2]), (None if sys.argv[3] == "none" else float(sys.argv[3])), sys.argv[4]
nc = int(sys.argv[5]) if len(sys.argv) > 5 else None
t0 = time.perf_counter()
r = design(load_system(name), h, d, controller=ctrl, nc=nc)
wall = time.perf_counter() - t0
scs_rounds = [(i, j) for i, c in enumerate(calls) for j, rd in enumerate(c["rounds"]) if rd["last"] == "SCS" or any(s.startswith("SCS") for s in rd["solvers"])]
direct = sum(1 for i, j in scs_rounds if calls[i]["rounds"][j]["cert"] and calls[i]["rounds"][j]["last"] == "SCS")
after = sum(1 for i, j in scs_rounds if calls[i]["rounds"][j]["last"] == "SCS" and not calls[i]["rounds"][j]["cert"]
            and any(rd["cert"] for rd in calls[i]["rounds"][j + 1:]))
# does the call's result depend on the SCS round? the call certified only after an uncertified SCS round
print(json.dumps({"case": sys.argv[1:], "gamma": r.gamma, "certified": r.certified, "wall": round(wall, 2),
                  "sdp": getattr(r.solves, "sdp", None), "fg_calls": len(calls), "scs_attempts": scs["n"],
                  "scs_wall": round(scs["wall"], 2), "scs_status": scs["status"],
                  "scs_objs": [None if o is None else round(o, 4) for o in scs["objs"]][:12],
                  "scs_round_certified": direct, "certified_after_uncertified_scs_round": after,
                  "cert_solver_scs_calls": sum(1 for c in calls if c["cert_solver"] == "SCS"),
                  "margin_scs_certs": marg["scs_cert"]}))
