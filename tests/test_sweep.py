"""Sweeps: spec validation, honest statuses, resume after kill -9, refusal of a changed spec,
local workers and a Dask cluster giving the same map."""
from __future__ import annotations

import csv
import os
import signal
import sqlite3
import subprocess
import sys
import time
import types
from pathlib import Path

import numpy as np
import pytest

from jaxdelay import InputError, load_system
from jaxdelay.sweep import load_spec, load_result, run_sweep, spec_from_dict
from jaxdelay.verification import verify
from jaxdelay.certificate import from_dict as cert_from_dict

F2 = [[-151.5769, -36.6976]]          # the paper's Example 2 SOF gain
H_GRID = [0.2, 0.6, 1.0, 1.4]
G_GRID = [1.5, 2.01, 2.05, 2.2, 3.0]


def write_spec(folder: Path, name="s.toml", **over) -> Path:
    body = {
        "system": '"paper:2"', "controller": '"sof"', "condition": '"corollary1"', "gain": str(F2),
        "grid_h": str(H_GRID), "grid_g": str(G_GRID), "extra": "",
    }
    body.update(over)
    text = (f"system = {body['system']}\ncontroller = {body['controller']}\ncondition = {body['condition']}\n"
            + (f"gain = {body['gain']}\n" if body["gain"] else "") + body["extra"] + "\n"
            f"[grid]\nh_max = {body['grid_h']}\ngamma = {body['grid_g']}\n" + body.get("grid_extra", "")
            + "\n[screen]\nn_delays = 9\nn_samples = 0\n")
    p = folder / name
    p.write_text(text)
    return p


def cli(*args):
    """Run the CLI in this process; returns (exit code, stdout, stderr)."""
    import io
    from contextlib import redirect_stderr, redirect_stdout
    from jaxdelay.cli import main
    out, err = io.StringIO(), io.StringIO()
    with redirect_stdout(out), redirect_stderr(err):
        with pytest.raises(SystemExit) as e:
            main(list(args))
    return e.value.code, out.getvalue(), err.getvalue()


def read_csv(path):
    with open(path) as f:
        return list(csv.DictReader(f))


# -- spec validation ------------------------------------------------------------------------

@pytest.mark.parametrize("over, field", [
    ({"controller": '"pid"'}, "controller"),
    ({"condition": '"theorem9"'}, "condition"),
    ({"gain": "[[1.0, 2.0, 3.0]]"}, "gain"),
    ({"grid_g": "[1.0, -2.0]"}, "grid.gamma"),
    ({"grid_h": "{start = 0.1, stop = 1.0}"}, "grid.h_max"),
    ({"grid_h": "[]"}, "grid.h_max"),
    ({"grid_extra": "d = [0.0, 0.5]\n"}, "grid.d"),          # d axis with corollary1
    ({"condition": '"theorem1"'}, "grid.d"),                 # theorem1 without d
    ({"extra": "bogus = 1\n"}, "bogus"),
    ({"extra": 'solvers = ["FOO"]\n'}, "solvers"),
    ({"system": '"missing.toml"'}, "system"),
    ({"controller": '"dof"', "gain": ""}, "nc"),
])
def test_bad_spec_exit_2_names_field(tmp_path, over, field):
    spec = write_spec(tmp_path, **over)
    code, out, err = cli("sweep", str(spec), "--out", str(tmp_path / "o"), "--workers", "1", "--no-progress")
    assert code == 2, err
    assert err.startswith("error: ") and str(spec) in err and f"'{field}'" in err, err
    assert "Traceback" not in err and out == ""


def test_spec_ranges_and_canonical_digest(tmp_path):
    s = spec_from_dict({"system": "paper:2", "grid": {"h_max": {"start": 0.05, "stop": 1.0, "step": 0.05},
                                                      "gamma": {"start": 1.0, "stop": 3.0, "num": 5}}})
    assert len(s.h_max) == 20 and s.h_max[0] == 0.05 and s.h_max[-1] == 1.0 and s.h_max[2] == 0.15
    assert s.gamma == (1.0, 1.5, 2.0, 2.5, 3.0) and s.d == (None,) and not s.fixed_gain
    s2 = spec_from_dict({"system": "paper:2", "name": "other", "grid": {"h_max": list(s.h_max), "gamma": list(s.gamma)}})
    assert s.digest() == s2.digest()           # names and comments do not change the sweep
    s3 = spec_from_dict({"system": "paper:2", "grid": {"h_max": list(s.h_max), "gamma": [1.0, 2.0]}})
    assert s3.digest() != s.digest()


# -- a fixed-gain sweep end to end --------------------------------------------------------

@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The small fixed-gain sweep, run once in this process (the map other tests compare with)."""
    d = tmp_path_factory.mktemp("ref")
    spec = write_spec(d)
    summary = run_sweep(load_spec(spec), d / "out", workers=1, progress=False)
    return spec, d / "out", summary


def test_fixed_gain_statuses_are_honest(reference):
    spec, out, summary = reference
    rows = read_csv(out / "points.csv")
    assert len(rows) == len(H_GRID) * len(G_GRID)
    assert {(float(r["h_max"]), float(r["gamma"])) for r in rows} == {(h, g) for h in H_GRID for g in G_GRID}
    system = load_system("paper:2")
    res = load_result(out)
    con = sqlite3.connect(out / "results.sqlite")
    certs = {h: c for h, c in con.execute("SELECT h_max, certificate FROM columns WHERE certificate IS NOT NULL")}
    for r in rows:
        h, g, st = float(r["h_max"]), float(r["gamma"]), r["status"]
        lb = float(r["lower_bound"]) if r["lower_bound"] else 0.0
        if st == "certified":
            # the column's certificate, re-verified here independently at this γ
            import json
            import dataclasses
            c = cert_from_dict(json.loads(certs[h]))
            assert float(r["gamma_star"]) <= g
            assert verify(system, dataclasses.replace(c, gamma=g)).certified
        elif st == "infeasible":
            assert r["decided_by"] == "screen"
            assert lb == float("inf") or g < lb  # the constant-delay H∞ norm really exceeds γ
        elif st == "not_certified":
            assert (not r["gamma_star"]) or g < float(r["gamma_star"])
            assert g >= lb * (1 - 1e-8)
    statuses = {r["status"] for r in rows}
    assert {"certified", "infeasible"} <= statuses
    # γ = 1.5 is below the loop's H∞ norm (≈ 2.0) at every h_max: proven, no SDP needed there
    assert all(r["status"] == "infeasible" for r in rows if float(r["gamma"]) == 1.5)
    # SDPs only where open, at most one per column
    assert summary.sdp_columns <= len(H_GRID) and summary.sdp_columns >= 1
    assert res.status.shape == (1, len(H_GRID), len(G_GRID)) and (res.status != "").all()
    assert (out / "heatmap.png").stat().st_size > 1000 and (out / "heatmap.svg").exists()
    # monotone in γ: once certified in a column, certified above
    for i_h in range(len(H_GRID)):
        col = list(res.status[0, i_h])
        if "certified" in col:
            k = col.index("certified")
            assert all(s == "certified" for s in col[k:])


def test_unstable_gain_is_infeasible_everywhere(tmp_path):
    spec = write_spec(tmp_path, gain="[[151.5769, -36.6976]]", grid_g="[2.0, 50.0]")
    summary = run_sweep(load_spec(spec), tmp_path / "o", workers=1, progress=False, plot=False)
    rows = read_csv(tmp_path / "o" / "points.csv")
    assert {r["status"] for r in rows} == {"infeasible"}
    assert all("unstable" in r["message"] for r in rows)
    assert summary.sdp_columns == 0                   # nothing left open, no SDP spent


def test_rerun_resumes_and_changed_spec_is_refused(reference, tmp_path):
    spec, out, _ = reference
    before = sqlite3.connect(out / "results.sqlite").execute("SELECT i_d, i_h, i_g, status, finished FROM points").fetchall()
    code, _, err = cli("sweep", str(spec), "--out", str(out), "--workers", "1", "--no-progress", "--no-plot")
    assert code == 0, err
    after = sqlite3.connect(out / "results.sqlite").execute("SELECT i_d, i_h, i_g, status, finished FROM points").fetchall()
    assert sorted(before) == sorted(after)            # nothing recomputed
    assert "0 columns solved" in err
    changed = write_spec(tmp_path, name="changed.toml", grid_g="[1.5, 2.5]")
    code, _, err = cli("sweep", str(changed), "--out", str(out), "--workers", "1", "--no-progress")
    assert code == 2 and "grid.gamma" in err and "different sweep" in err, err
    code, _, err = cli("sweep", str(write_spec(tmp_path, name="g.toml", gain="[[-130.0, -31.0]]")), "--out", str(out),
                       "--workers", "1", "--no-progress")
    assert code == 2 and "gain" in err, err


def test_kill_9_loses_nothing(reference, tmp_path):
    """A real ``kill -9`` of ``jaxdelay sweep`` mid-run; the rerun completes the map with every
    point exactly once, keeps what was written, and matches the uninterrupted run."""
    spec, ref_out, _ = reference
    out = tmp_path / "k"
    env = dict(os.environ, JAXDELAY_SWEEP_TEST_DELAY="0.4")
    cmd = [sys.executable, "-m", "jaxdelay", "sweep", str(spec), "--out", str(out), "--workers", "2", "--no-progress", "--no-plot"]
    p = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True)
    db = out / "results.sqlite"
    deadline = time.time() + 90
    n_sdp_cols = 0
    while time.time() < deadline and p.poll() is None:
        if db.exists():
            try:
                n_sdp_cols = sqlite3.connect(db, timeout=5).execute("SELECT COUNT(*) FROM columns WHERE sdp = 1").fetchone()[0]
            except sqlite3.OperationalError:
                n_sdp_cols = 0
            if n_sdp_cols >= 1:
                break
        time.sleep(0.05)
    assert p.poll() is None, "sweep finished before it could be killed: " + p.stderr.read().decode()
    workers = [int(x) for x in subprocess.run(["pgrep", "-P", str(p.pid)], capture_output=True, text=True).stdout.split()]
    assert workers, "no worker processes seen"
    os.kill(p.pid, signal.SIGKILL)
    p.wait(10)
    con = sqlite3.connect(db)
    kept = con.execute("SELECT i_d, i_h, i_g, status, finished FROM points").fetchall()
    con.close()
    total = len(H_GRID) * len(G_GRID)
    assert 0 < len(kept) < total
    # worker processes notice their coordinator is gone and exit
    t_end = time.time() + 10
    while time.time() < t_end and any(Path(f"/proc/{w}").exists() and "zombie" not in _state(w) for w in workers):
        time.sleep(0.1)
    assert not [w for w in workers if Path(f"/proc/{w}").exists() and "zombie" not in _state(w)], "orphaned workers"
    cmd[cmd.index("--workers") + 1] = "1"
    r = subprocess.run(cmd, env=dict(os.environ), capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    con = sqlite3.connect(db)
    rows = con.execute("SELECT i_d, i_h, i_g, status, finished FROM points").fetchall()
    assert len(rows) == total and len({r[:3] for r in rows}) == total
    assert set(kept) <= set(rows)                       # what survived was kept, not redone
    ref = {r["h_max"] + "/" + r["gamma"]: r["status"] for r in read_csv(ref_out / "points.csv")}
    got = {r["h_max"] + "/" + r["gamma"]: r["status"] for r in read_csv(out / "points.csv")}
    assert got == ref


def _state(pid) -> str:
    try:
        return Path(f"/proc/{pid}/status").read_text().lower()
    except OSError:
        return "zombie"


def test_plot_command_redraws(reference, tmp_path):
    _, out, _ = reference
    (out / "heatmap.png").unlink()
    code, o, err = cli("plot", str(out), "--json")
    assert code == 0, err
    assert (out / "heatmap.png").exists() and '"files"' in o
    code, _, err = cli("plot", str(tmp_path))
    assert code == 2 and "results.sqlite" in err


def test_dask_local_cluster_matches_local_run(reference, tmp_path):
    distributed = pytest.importorskip("distributed")
    spec, ref_out, _ = reference
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        summary = run_sweep(load_spec(spec), tmp_path / "dask", scheduler=cluster.scheduler_address, progress=False, plot=False)
    assert summary.executor.startswith("Dask")
    ref = read_csv(ref_out / "points.csv")
    got = read_csv(tmp_path / "dask" / "points.csv")
    key = lambda r: (r["h_max"], r["gamma"])
    assert [(key(r), r["status"]) for r in got] == [(key(r), r["status"]) for r in ref]
    for a, b in zip(got, ref):
        if a["gamma_star"]:
            assert float(a["gamma_star"]) == pytest.approx(float(b["gamma_star"]), rel=1e-6)


def test_bad_scheduler_address_is_exit_2(reference, tmp_path, monkeypatch):
    pytest.importorskip("distributed")
    monkeypatch.setenv("JAXDELAY_DASK_TIMEOUT", "1s")
    spec, _, _ = reference
    code, _, err = cli("sweep", str(spec), "--out", str(tmp_path / "x"), "--scheduler", "tcp://127.0.0.1:1", "--no-progress")
    assert code == 2 and "--scheduler" in err, err


# -- synthesis sweeps (the plumbing, with a stand-in for design) ----------------------------

def test_synthesis_columns_chain_warm_starts(tmp_path, monkeypatch):
    """Each column calls design once, warm-started from the previous h_max's controller, certified at this
    column's h_max (the neighbour analysis, handed over so that the design does not solve it again); every
    γ ≥ γ* is certified (re-verified), γ below the feedthrough bound √2 is infeasible for every
    controller, the rest not_certified."""
    from jaxdelay.lmi.analysis import analyze

    calls = []

    def fake_design(system, h_max, d=None, *, controller="sof", nc=None, gamma=None, warm_start=None, **kw):
        calls.append((h_max, warm_start))
        r = analyze(system, np.array(F2), h_max, d)
        return types.SimpleNamespace(certified=r.certified, gamma=r.gamma, certificate=r.certificate, iterations=3,
                                     status=r.status, reasons=r.reasons)

    mod = types.ModuleType("jaxdelay.synthesis")
    mod.design = fake_design
    monkeypatch.setitem(sys.modules, "jaxdelay.synthesis", mod)
    spec = write_spec(tmp_path, gain="", grid_h="[0.2, 0.6, 1.0]", grid_g="[1.2, 1.9, 2.1, 3.0]")
    summary = run_sweep(load_spec(spec), tmp_path / "o", workers=1, progress=False)
    assert [c[0] for c in calls] == [0.2, 0.6, 1.0]
    assert calls[0][1] is None and calls[1][1] is not None and calls[1][1].h_max == 0.6 and calls[2][1].h_max == 1.0
    assert np.array_equal(calls[1][1].gain(), np.array(F2)) and np.array_equal(calls[2][1].gain(), np.array(F2))
    res = load_result(tmp_path / "o")
    assert (res.status[0, :, 0] == "infeasible").all()            # 1.2 < √2: no controller at all
    assert (res.status[0, :, 1] == "not_certified").all()         # 1.9: open (LMI gap)
    assert (res.status[0, :, 3] == "certified").all()
    assert np.allclose(res.lower_bound[0], np.sqrt(2))
    assert np.isfinite(res.gamma_star[0]).all() and np.isfinite(res.gamma_hinf[0]).all()
    assert (res.gamma_hinf[0] <= res.gamma_star[0]).all()         # the designed loop's norm is below its certificate
    assert summary.sdp_columns == 3 and summary.sdp_solves >= 18   # 2 per iteration, plus the neighbour-gain checks


@pytest.mark.slow
def test_real_synthesis_sweep_example2(tmp_path):
    """A small real synthesis sweep (jaxdelay.synthesis.design): the feedthrough bound √2 proves
    γ = 1.4 impossible for every controller, large γ are certified, and every column's stored
    certificate verifies independently at each certified γ."""
    import dataclasses
    import json
    spec = write_spec(tmp_path, gain="", grid_h="[0.3, 0.5]", grid_g="[1.4, 1.9, 2.1, 3.0]")
    summary = run_sweep(load_spec(spec), tmp_path / "o", workers=1, progress=False, plot=False)
    res = load_result(tmp_path / "o")
    assert (res.status[0, :, 0] == "infeasible").all()
    assert (res.status[0, :, 2:] == "certified").all()
    assert summary.sdp_columns == 2 and summary.counts["error"] == 0
    system = load_system("paper:2")
    con = sqlite3.connect(tmp_path / "o" / "results.sqlite")
    for i_h, cert in con.execute("SELECT i_h, certificate FROM columns WHERE certificate IS NOT NULL"):
        c = cert_from_dict(json.loads(cert))
        for i_g, g in enumerate(res.gamma):
            if res.status[0, i_h, i_g] == "certified":
                assert verify(system, dataclasses.replace(c, gamma=float(g))).certified


def test_error_points_carry_the_message_and_are_retried(tmp_path, monkeypatch):
    import jaxdelay.lmi.analysis as an
    real = an.analyze

    def broken(*a, **k):
        raise RuntimeError("solver exploded")

    monkeypatch.setattr(an, "analyze", broken)
    spec = write_spec(tmp_path)
    code, _, err = cli("sweep", str(spec), "--out", str(tmp_path / "o"), "--workers", "1", "--no-progress", "--no-plot")
    assert code == 1, err                                  # ran, but some points could not be decided
    rows = read_csv(tmp_path / "o" / "points.csv")
    errs = [r for r in rows if r["status"] == "error"]
    assert errs and all("RuntimeError: solver exploded" in r["message"] for r in errs)
    assert {r["status"] for r in rows} <= {"error", "infeasible"}   # the screen's proofs stand without SDPs
    monkeypatch.setattr(an, "analyze", real)
    code, _, err = cli("sweep", str(spec), "--out", str(tmp_path / "o"), "--workers", "1", "--no-progress", "--no-plot")
    assert code == 0, err
    rows = read_csv(tmp_path / "o" / "points.csv")
    assert "error" not in {r["status"] for r in rows} and "certified" in {r["status"] for r in rows}


def test_second_sweep_in_the_same_folder_is_refused(tmp_path):
    from jaxdelay.sweep._run import _lock
    out = tmp_path / "o"
    out.mkdir()
    held = _lock(out)
    try:
        code, _, err = cli("sweep", str(write_spec(tmp_path)), "--out", str(out), "--workers", "1", "--no-progress")
        assert code == 2 and "another jaxdelay sweep is running" in err, err
    finally:
        held.close()


def test_theorem1_certificate_of_a_larger_d_serves_smaller_d(tmp_path, monkeypatch):
    """A certificate for rate bound d' holds for every d < d'; the sweep re-verifies it there and
    keeps the smaller γ*, so γ*(h_max, d) never decreases in d."""
    from jaxdelay.lmi.analysis import analyze

    def fake_design(system, h_max, d=None, *, controller="sof", nc=None, gamma=None, warm_start=None, **kw):
        F = F2 if d == 0.5 else [[-60.0, -14.0]]          # a worse controller for d = 0
        r = analyze(system, np.array(F), h_max, d)
        return types.SimpleNamespace(certified=r.certified, gamma=r.gamma, certificate=r.certificate, iterations=1,
                                     status=r.status, reasons=r.reasons)

    mod = types.ModuleType("jaxdelay.synthesis")
    mod.design = fake_design
    monkeypatch.setitem(sys.modules, "jaxdelay.synthesis", mod)
    spec = write_spec(tmp_path, gain="", condition='"theorem1"', grid_h="[0.3]", grid_g="[2.03, 2.5, 40.0]",
                      grid_extra="d = [0.0, 0.5]\n")
    # the neighbour-gain shortcut does not apply (one h_max per d), so each column is one fake design
    run_sweep(load_spec(spec), tmp_path / "o", workers=1, progress=False, plot=False)
    res = load_result(tmp_path / "o")
    g0 = analyze(load_system("paper:2"), np.array([[-60.0, -14.0]]), 0.3, 0.0).gamma
    assert res.gamma_star[1, 0] < g0                          # the d = 0.5 design is better ...
    assert res.gamma_star[0, 0] == pytest.approx(res.gamma_star[1, 0])   # ... and now serves d = 0 too
    assert list(res.status[0, 0]) == list(res.status[1, 0])
    con = sqlite3.connect(tmp_path / "o" / "results.sqlite")
    import json
    c = cert_from_dict(json.loads(con.execute("SELECT certificate FROM columns WHERE i_d = 0").fetchone()[0]))
    assert c.d == 0.0 and verify(load_system("paper:2"), c).certified


# -- monotone and scheduling-independent synthesis maps (issue 12) ---------------------------

def _synthesis_spec(tmp_path):
    return write_spec(tmp_path, gain="", grid_h="[0.2, 0.3, 0.4, 0.5, 0.6]", grid_g="[1.4, 1.95, 2.05, 2.2, 3.0]",
                      extra="[design]\nmax_iter = 8\nstarts = 1\n")


def _assert_monotone(res):
    gs = np.where(np.isfinite(res.gamma_star), res.gamma_star, np.inf)
    assert np.all(np.diff(gs, axis=1) >= 0), gs        # non-decreasing in h_max
    assert np.all(np.diff(gs, axis=0) >= 0), gs        # and in d
    cert = res.status == "certified"
    # a status agrees with γ*: certified exactly at the grid γ ≥ γ*
    assert np.array_equal(cert, res.gamma[None, None, :] >= gs[..., None])


def test_synthesis_map_is_monotone_and_independent_of_workers(tmp_path, monkeypatch):
    """The same spec gives byte-identical points.csv with 1 and 2 workers (continuation order fixed
    by the grid), and γ*(h_max) is non-decreasing with every status consistent with it."""
    import jaxdelay.sweep._run as run_mod
    monkeypatch.setattr(run_mod, "CHAIN_LEN", 2)        # split the chain into pieces even on this small grid
    spec = _synthesis_spec(tmp_path)
    run_sweep(load_spec(spec), tmp_path / "w1", workers=1, progress=False, plot=False)
    run_sweep(load_spec(spec), tmp_path / "w2", workers=2, progress=False, plot=False)
    a = (tmp_path / "w1" / "points.csv").read_text()
    b = (tmp_path / "w2" / "points.csv").read_text()
    assert a == b
    _assert_monotone(load_result(tmp_path / "w1"))


@pytest.mark.slow
def test_synthesis_map_same_on_dask(tmp_path, monkeypatch):
    distributed = pytest.importorskip("distributed")
    import jaxdelay.sweep._run as run_mod
    monkeypatch.setattr(run_mod, "CHAIN_LEN", 2)
    spec = _synthesis_spec(tmp_path)
    run_sweep(load_spec(spec), tmp_path / "w1", workers=1, progress=False, plot=False)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        run_sweep(load_spec(spec), tmp_path / "dask", scheduler=cluster.scheduler_address, progress=False, plot=False)
    assert (tmp_path / "w1" / "points.csv").read_text() == (tmp_path / "dask" / "points.csv").read_text()


def _map_with_gamma_at_02(tmp_path, monkeypatch, gamma_02):
    """A two-column map (h_max 0.2, 0.3) of F2 whose "design" is a fixed-gain analysis: min γ at 0.3,
    only feasibility at ``gamma_02`` at 0.2 (a poorer certificate there). Returns (summary, result)."""
    from jaxdelay.lmi.analysis import analyze

    def fake_design(system, h_max, d=None, *, controller="sof", nc=None, gamma=None, warm_start=None, **kw):
        r = analyze(system, np.array(F2), h_max, d, None if h_max > 0.25 else gamma_02)
        return types.SimpleNamespace(certified=r.certified, gamma=r.gamma, certificate=r.certificate, iterations=1,
                                     status=r.status, reasons=r.reasons)

    mod = types.ModuleType("jaxdelay.synthesis")
    mod.design = fake_design
    monkeypatch.setitem(sys.modules, "jaxdelay.synthesis", mod)
    spec = write_spec(tmp_path, gain="", grid_h="[0.2, 0.3]", grid_g="[2.03, 2.06, 2.5, 40.0]")
    summary = run_sweep(load_spec(spec), tmp_path / "o", workers=1, progress=False, plot=False)
    return summary, load_result(tmp_path / "o")


def test_neighbour_certificate_is_pulled_down(tmp_path, monkeypatch):
    """A worse design at the smaller h_max is replaced by the larger h_max's certificate, re-verified
    there (the same matrices are a certificate at every smaller h_max): γ* becomes non-decreasing."""
    from jaxdelay.lmi.analysis import analyze

    summary, res = _map_with_gamma_at_02(tmp_path, monkeypatch, 5.0)
    system = load_system("paper:2")
    g_03 = analyze(system, np.array(F2), 0.3, None).gamma
    assert res.gamma_star[0, 0] <= g_03 * (1 + 1e-9) < 5.0     # the h_max = 0.3 certificate serves 0.2
    _assert_monotone(res)
    assert summary.monotone["downward"] + summary.monotone["upward"] >= 1
    con = sqlite3.connect(tmp_path / "o" / "results.sqlite")
    import json
    c = cert_from_dict(json.loads(con.execute("SELECT certificate FROM columns WHERE i_h = 0").fetchone()[0]))
    assert c.h_max == 0.2 and verify(system, c).certified


def _column_controllers(out):
    """{(i_d, i_h): certificate} of a sweep's columns."""
    import json
    con = sqlite3.connect(out / "results.sqlite")
    return {(i_d, i_h): cert_from_dict(json.loads(c))
            for i_d, i_h, c in con.execute("SELECT i_d, i_h, certificate FROM columns WHERE certificate IS NOT NULL")}


def _assert_larger_h_controllers_are_no_better(spec, res, out, rtol=1e-6):
    """Each column's γ* is at most the γ that the controller of any column at a larger h_max (same d)
    certifies when analysed at this column (the same analysis the sweep runs, on this machine, hence
    the tight ``rtol``). Returns the number of pairs compared."""
    from jaxdelay.lmi.analysis import analyze

    ctrl = _column_controllers(out)
    system = spec.system
    pairs = 0
    for (i_d, j), c in ctrl.items():
        for i in range(j):
            r = analyze(system, c.controller, float(spec.h_max[i]), spec.d[i_d],
                        condition=spec.condition_at(spec.d[i_d]))
            if r.certified:
                pairs += 1
                assert res.gamma_star[i_d, i] <= r.gamma * (1 + rtol), (i_d, i, j, res.gamma_star[i_d, i], r.gamma)
    return pairs


def test_larger_h_max_controller_is_analysed_at_the_smaller(tmp_path, monkeypatch):
    """The controller certified at the larger h_max is a candidate at the smaller one: analysed there
    (new matrices) it certifies a smaller γ than the smaller column's own design, although its
    certificate's γ at the larger h_max (what the downward move re-states) is larger. Before, the
    map kept the poorer design (γ*(0.2) = γ of 0.9·F2 at 0.2, above F2's at 0.2)."""
    from jaxdelay.lmi.analysis import analyze

    Fb = (0.9 * np.array(F2)).tolist()

    def fake_design(system, h_max, d=None, *, controller="sof", nc=None, gamma=None, warm_start=None, **kw):
        r = analyze(system, np.array(Fb if h_max < 0.25 else F2), h_max, d)
        return types.SimpleNamespace(certified=r.certified, gamma=r.gamma, certificate=r.certificate, iterations=1,
                                     status=r.status, reasons=r.reasons)

    mod = types.ModuleType("jaxdelay.synthesis")
    mod.design = fake_design
    monkeypatch.setitem(sys.modules, "jaxdelay.synthesis", mod)
    path = write_spec(tmp_path, gain="", grid_h="[0.2, 0.3]", grid_g="[2.0, 2.0135, 2.05, 3.0]")
    spec = load_spec(path)
    system = load_system("paper:2")
    g_b, g_2, g_2_at_03 = (analyze(system, np.array(F), h, None).gamma for F, h in ((Fb, 0.2), (F2, 0.2), (F2, 0.3)))
    assert g_2 < g_b < g_2_at_03          # the case: neither the design nor the downward move gives F2's γ at 0.2
    run_sweep(spec, tmp_path / "o", workers=1, progress=False, plot=False)
    res = load_result(tmp_path / "o")
    assert _assert_larger_h_controllers_are_no_better(spec, res, tmp_path / "o") == 1
    assert res.gamma_star[0, 0] < g_b
    _assert_monotone(res)
    c = _column_controllers(tmp_path / "o")[(0, 0)]
    assert c.h_max == 0.2 and verify(system, c).certified


@pytest.mark.parametrize("case", [
    # Example 1 around the paper's point (the map's γ*(1.2, 0.5) was 0.100157 against 0.100063 of the
    # controller designed at 1.21), Example 2, and a generated plant (jaxdelay/data/own, benchmark h_max 4)
    dict(system='"paper:1"', condition='"theorem1"', grid_h="[1.2, 1.21]", grid_g="[0.1001, 0.2]",
         grid_extra="d = [0.5]\n"),
    dict(system='"paper:2"', condition='"corollary1"', grid_h="[0.3, 0.51]", grid_g="[2.05, 3.0]"),
    dict(system=f'"{Path(__file__).parents[1] / "jaxdelay" / "data" / "own" / "plant1.toml"}"',
         condition='"corollary1"', grid_h="[3.0, 4.0]", grid_g="[10.0]"),
])
def test_real_synthesis_maps_take_larger_h_controllers(tmp_path, case):
    """Real designs: no column's γ* exceeds what a larger h_max column's controller certifies there."""
    path = write_spec(tmp_path, gain="", controller='"sof"', extra="[design]\nmax_iter = 12\nstarts = 2\n", **case)
    spec = load_spec(path)
    run_sweep(spec, tmp_path / "o", workers=1, progress=False, plot=False)
    res = load_result(tmp_path / "o")
    _assert_larger_h_controllers_are_no_better(spec, res, tmp_path / "o")
    _assert_monotone(res)


def test_sof_gain_from_a_certificate_file(tmp_path):
    """`gain = "cert.json"` (relative to the spec) reads the certificate's F; a DOF certificate is refused for SOF."""
    import shutil
    from pathlib import Path

    import jaxdelay
    data = Path(jaxdelay.__file__).parent / "data" / "certificates"
    shutil.copy(data / "paper2_sof.json", tmp_path / "c.json")
    shutil.copy(data / "paper2_dof.json", tmp_path / "d.json")
    spec = tmp_path / "s.toml"
    spec.write_text('system = "paper:2"\ngain = "c.json"\n[grid]\nh_max = [0.3]\ngamma = [3.0]\n')
    s = load_spec(spec)
    cert = jaxdelay.load_certificate(tmp_path / "c.json")
    np.testing.assert_array_equal(s.gain, cert.controller["F"])
    spec.write_text('system = "paper:2"\ngain = "d.json"\n[grid]\nh_max = [0.3]\ngamma = [3.0]\n')
    with pytest.raises(InputError, match="holds a dof controller"):
        load_spec(spec)


@pytest.mark.parametrize("workers", [1, 2])
def test_resumed_sweep_never_ends_worse(tmp_path, monkeypatch, workers):
    """Issue 15: delete the last columns of a finished results database and resume; every column's
    γ* is no worse than the uninterrupted run's, and no certified point is lost. (Formerly a strict
    xfail: the resumed run warm-started from the nearest stored column, not from the column the
    uninterrupted run used.)"""
    import shutil
    import sqlite3

    import jaxdelay.sweep._run as run_mod
    monkeypatch.setattr(run_mod, "CHAIN_LEN", 2)
    spec = _synthesis_spec(tmp_path)
    run_sweep(load_spec(spec), tmp_path / "full", workers=1, progress=False, plot=False)
    shutil.copytree(tmp_path / "full", tmp_path / "cut")
    con = sqlite3.connect(tmp_path / "cut" / "results.sqlite")
    last = con.execute("SELECT MAX(i_h) FROM columns").fetchone()[0]
    with con:
        con.execute("DELETE FROM columns WHERE i_h >= ?", (last - 1,))
        con.execute("DELETE FROM points WHERE i_h >= ?", (last - 1,))
    con.close()
    run_sweep(load_spec(spec), tmp_path / "cut", workers=workers, progress=False, plot=False)
    full, cut = load_result(tmp_path / "full"), load_result(tmp_path / "cut")
    g_full, g_cut = np.asarray(full.gamma_star, float), np.asarray(cut.gamma_star, float)
    ok = np.isfinite(g_full)
    assert np.all(np.isfinite(g_cut[ok])) and np.all(g_cut[ok] <= g_full[ok] * (1 + 1e-9))
    # every column gets the warm start the uninterrupted run gave it: the same designs
    np.testing.assert_array_equal(g_cut, g_full)
    assert np.all((np.asarray(cut.status) == "certified") >= (np.asarray(full.status) == "certified"))


def test_frozen_norm_is_the_closed_form_bound():
    """The one lower bound of a gain (sweep/_screen.frozen_norm, also reproduce's column): for
    ẋ = a x + a_h x(t − h) + w, z = x with a < −a_h < 0, |jω − a − a_h e^{−jωh}| ≥ |a + a_h| with
    equality at ω = 0, so every frozen loop's H∞ norm is 1/|a + a_h|; the largest over the two
    vertices is the bound. A loop with a + a_h > 0 is proven unstable: inf."""
    from jaxdelay._system import make_system
    from jaxdelay.sweep._screen import frozen_norm

    s = make_system(Ah=[[1.0]], Bw=[[1.0]], Bu=[[1.0]], Cz=[[1.0]], Cy=[[1.0]], vertices=[{"A": [[-2.0]]}, {"A": [[-3.5]]}])
    assert frozen_norm(s, np.zeros((1, 1)), 0.7) == pytest.approx(1.0, rel=1e-6)
    assert frozen_norm(s, np.array([[-1.5]]), 0.7) == pytest.approx(1 / 2.5, rel=1e-6)  # u = F y shifts a by F
    assert frozen_norm(s, np.array([[1.5]]), 0.7) == np.inf


def test_downward_offer_is_taken_however_small_the_gain(tmp_path, monkeypatch):
    """γ* is non-decreasing exactly, not to a tolerance: a smaller h_max whose own certificate is only
    5e-7 (relative) above the larger h_max's takes that certificate (seen on the Example 1 map:
    0.10000867 at h_max = 0.2 against 0.10000860 at 0.4, d = 0.25)."""
    from jaxdelay.lmi.analysis import analyze

    g_03 = analyze(load_system("paper:2"), np.array(F2), 0.3, None).gamma
    summary, res = _map_with_gamma_at_02(tmp_path, monkeypatch, g_03 * (1 + 5e-7))
    assert summary.monotone["downward"] >= 1
    assert res.gamma_star[0, 0] == res.gamma_star[0, 1] == pytest.approx(g_03, rel=1e-12)
    _assert_monotone(res)


def test_spawned_workers_share_the_compilation_cache(tmp_path, monkeypatch):
    """A local worker process gets the coordinator's persistent JAX compilation cache (JAX's
    configuration is not inherited by spawned processes)."""
    # A user's JAX_COMPILATION_CACHE_DIR reaches the worker through its environment and wins there,
    # as it does in the coordinator; this test sets the coordinator's folder in-process only.
    monkeypatch.delenv("JAX_COMPILATION_CACHE_DIR", raising=False)
    import concurrent.futures as cf
    import multiprocessing as mp
    import jax
    from jaxdelay.sweep import _executors, _work

    old = jax.config.jax_compilation_cache_dir, jax.config.jax_persistent_cache_min_compile_time_secs
    try:
        jax.config.update("jax_compilation_cache_dir", str(tmp_path / "xla"))
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
        cache = _executors._compile_cache()
        assert cache[:2] == (str(tmp_path / "xla"), 0.0)
        export = _executors._export_cache()
        from jaxdelay import _aot
        assert export == _aot.cache_dir() and export is not None   # the tests enable it as the CLI does
        with cf.ProcessPoolExecutor(1, mp_context=mp.get_context("spawn"), initializer=_work.init_local_worker,
                                    initargs=(os.getpid(), cache, export)) as pool:
            got = pool.submit(_cache_config).result(timeout=120)
            got_export = pool.submit(_export_config).result(timeout=120)
        assert got == (str(tmp_path / "xla"), 0.0)
        assert got_export == export
    finally:
        jax.config.update("jax_compilation_cache_dir", old[0])
        jax.config.update("jax_persistent_cache_min_compile_time_secs", old[1])


def _export_config():
    from jaxdelay import _aot
    return _aot.cache_dir()


def _cache_config():
    import jax
    return jax.config.jax_compilation_cache_dir, jax.config.jax_persistent_cache_min_compile_time_secs


def test_local_workers_take_columns_only_once_warmed_up():
    """A spawned worker counts as a slot only after its warm-up (imports) is done, and the
    coordinator can wait on the warm-up to fill the slot at once; with no warm-up started every
    worker counts (the old behaviour)."""
    import concurrent.futures as cf
    from jaxdelay.sweep._executors import LocalExecutor

    ex = LocalExecutor(2)
    try:
        assert ex.slots == 2 and ex.pending() == []
        ex.warm_up(design=True)
        first = ex.pending()
        assert ex.slots == 1 + (not first)            # 1 while the worker imports
        cf.wait(first, timeout=180)
        assert ex.pending() == [] and ex.slots == 2
        assert all(f.exception() is None for f in first)
        ex.warm_up()                                   # a second call starts nothing new
        assert ex.slots == 2 and ex.pending() == []
        here = ex.submit(os.getpid)                    # the first task in flight: this process's
        there = ex.submit(os.getpid)                   # the next: the spawned worker's
        ex.run_local()
        assert here.result(timeout=1) == os.getpid()
        assert there.result(timeout=60) != os.getpid()
    finally:
        ex.close()


def test_monotone_offers_are_analysed_under_the_spec_condition(tmp_path, monkeypatch):
    """The upward offers of a Wirtinger map (a neighbour's controller analysed at a column) are
    judged by the Wirtinger condition, not the paper's (before: always the paper's)."""
    import jaxdelay.sweep._work as work
    seen = []
    orig = work.fixed_gain_column

    def recording(system, controller, h_max, d, gammas, chain=None, condition=None):
        seen.append(getattr(condition, "name", condition))
        return orig(system, controller, h_max, d, gammas, chain, condition)

    monkeypatch.setattr(work, "fixed_gain_column", recording)
    spec = write_spec(tmp_path, gain="", condition='"wirtinger"', grid_h="[0.2, 0.4, 0.6]", grid_g="[1.95, 2.2, 3.0]",
                      extra="[design]\nmax_iter = 6\nstarts = 1\n")
    run_sweep(load_spec(spec), tmp_path / "o", workers=1, progress=False, plot=False)
    assert seen, "no upward offer was analysed"
    assert set(seen) == {"wirtinger"}, seen


@pytest.mark.parametrize("system", ["paper:2", "paper:1"])
def test_design_warm_up_compiles_what_the_first_column_runs(tmp_path, system):
    """warm_design_programs (the CLI runs it beside its start-up imports) leaves nothing for the first
    column to compile: after it, the start search and both norms of the designed loop add no entry to the
    batched functions' compiled caches (with the library's default, no export cache)."""
    from jaxdelay.batched._hinf_range import _range_batched
    from jaxdelay.batched._margin import _margin_batched
    from jaxdelay.batched._screen import _frozen_loops, _tail
    from jaxdelay.sweep._screen import frozen_norm, warm_design_programs
    from jaxdelay.synthesis._start import search_start

    spec = load_spec(write_spec(tmp_path, gain="", system=f"\"{system}\"", grid_h="[0.2, 0.6]", grid_g="[1.2, 3.0]"))
    fns = (_range_batched, _margin_batched, _frozen_loops, _tail)
    warm_design_programs(spec)
    sizes = [f._cache_size() for f in fns]
    plant = spec.system
    best = search_start(plant, 0.6)
    F = best[0][1] if best else np.zeros((plant.m, plant.p))
    frozen_norm(plant, F, 0.6)                                                   # the design's _poor
    frozen_norm(plant, F, 0.6, n_samples=spec.screen.get("n_samples", 8))        # the sweep's gamma_hinf
    assert [f._cache_size() for f in fns] == sizes
