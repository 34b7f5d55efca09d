"""Interrupted work: a sweep killed by SIGINT, SIGTERM or SIGKILL resumes with no point lost or
duplicated; an interrupted certificate write leaves no half-written file.

The sweep is a real ``python -m jaxdelay sweep`` subprocess, slowed by the sweep's test hook
``JAXDELAY_SWEEP_TEST_DELAY`` so that the signal lands mid-run, after at least one column was stored.
"""
from __future__ import annotations

import csv
import json
import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from jaxdelay import load_system
from jaxdelay.certificate import load_certificate, save_certificate
from jaxdelay.lmi.analysis import analyze

H_GRID = [0.2, 0.6, 1.0, 1.4]
G_GRID = [1.5, 2.05, 3.0]
SPEC = (f'system = "paper:2"\ncontroller = "sof"\ncondition = "corollary1"\ngain = [[-151.5769, -36.6976]]\n'
        f"[grid]\nh_max = {H_GRID}\ngamma = {G_GRID}\n[screen]\nn_delays = 5\nn_samples = 0\n")
TOTAL = len(H_GRID) * len(G_GRID)


def _points(db):
    con = sqlite3.connect(db, timeout=10)
    try:
        return con.execute("SELECT i_d, i_h, i_g, status FROM points").fetchall()
    finally:
        con.close()


def _statuses(folder):
    with open(folder / "points.csv") as f:
        return {(r["h_max"], r["gamma"]): r["status"] for r in csv.DictReader(f)}


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    from jaxdelay.sweep import load_spec, run_sweep

    d = tmp_path_factory.mktemp("ref")
    (d / "s.toml").write_text(SPEC)
    run_sweep(load_spec(d / "s.toml"), d / "out", workers=1, progress=False, plot=False)
    return d / "s.toml", _statuses(d / "out")


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM, signal.SIGKILL], ids=["SIGINT", "SIGTERM", "SIGKILL"])
def test_interrupted_sweep_resumes_exactly(reference, tmp_path, sig):
    spec, ref = reference
    out = tmp_path / "o"
    cmd = [sys.executable, "-m", "jaxdelay", "sweep", str(spec), "--out", str(out), "--workers", "1", "--no-progress", "--no-plot"]
    env = dict(os.environ, JAXDELAY_SWEEP_TEST_DELAY="0.5")
    p = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True)
    db = out / "results.sqlite"
    deadline = time.time() + 120
    while time.time() < deadline and p.poll() is None:
        try:
            if db.exists() and len(_points(db)) >= 1:
                break
        except sqlite3.OperationalError:
            pass
        time.sleep(0.05)
    assert p.poll() is None, "the sweep ended before it could be interrupted: " + p.stderr.read().decode()[-500:]
    os.kill(p.pid, sig)
    code = p.wait(30)
    err = p.stderr.read().decode()
    assert "Traceback" not in err, err[-2000:]
    if sig == signal.SIGINT:
        assert code == 130 and err.strip().splitlines()[-1].startswith("error: ")  # one line, not a traceback
    elif sig == signal.SIGTERM:
        assert code in (-signal.SIGTERM, 128 + signal.SIGTERM, 143), code
    else:
        assert code == -signal.SIGKILL
    kept = _points(db)
    assert 0 < len(kept) < TOTAL and len({k[:3] for k in kept}) == len(kept)
    assert not list(out.glob("*.tmp")) and not list(out.glob(".*.tmp")), "temporary files left behind"
    # resume in a fresh process, as a user would
    r = subprocess.run([c for c in cmd], capture_output=True, text=True, timeout=180)
    assert r.returncode == 0, r.stderr[-2000:]
    rows = _points(db)
    assert len(rows) == TOTAL and len({k[:3] for k in rows}) == TOTAL  # every point exactly once
    assert set(kept) <= set(rows)  # what was stored before the signal was kept, not redone differently
    assert _statuses(out) == ref  # and the map equals the uninterrupted one


# ---------------------------------------------------------------------------------------------
# certificate files


@pytest.fixture(scope="module")
def cert3():
    r = analyze(load_system("paper:3"), np.array([[-0.3704, -1.2470]]), 0.5)
    assert r.certified
    return r.certificate


class Boom(BaseException):
    pass


@pytest.mark.parametrize("exc", [KeyboardInterrupt, Boom, OSError])
def test_interrupted_write_keeps_the_old_file_and_leaves_no_temp(tmp_path, monkeypatch, cert3, exc):
    target = tmp_path / "c.json"
    target.write_text('{"old": true}\n')
    real_fsync = os.fsync

    def interrupt(fd):  # the data is half on its way to disk when the interrupt arrives
        raise exc("interrupted mid-write")

    monkeypatch.setattr(os, "fsync", interrupt)
    with pytest.raises(exc):
        save_certificate(cert3, target)
    monkeypatch.setattr(os, "fsync", real_fsync)
    assert json.loads(target.read_text()) == {"old": True}
    assert [p.name for p in tmp_path.iterdir()] == ["c.json"]


def test_write_is_a_rename(tmp_path, monkeypatch, cert3):
    """The target only ever appears complete: the rename is the last step."""
    target = tmp_path / "c.json"
    seen = []
    real = os.replace

    def spy(src, dst):
        seen.append((Path(src).parent == tmp_path, Path(dst) == target, target.exists()))
        json.loads(Path(src).read_text())  # the temporary file is complete before the rename
        return real(src, dst)

    monkeypatch.setattr(os, "replace", spy)
    save_certificate(cert3, target)
    assert seen == [(True, True, False)]
    assert load_certificate(target).gamma == cert3.gamma


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM, signal.SIGKILL], ids=["SIGINT", "SIGTERM", "SIGKILL"])
def test_killed_writer_never_leaves_a_partial_certificate(tmp_path, cert3, sig):
    """A subprocess rewriting a large certificate in a loop is killed at random moments: the file
    always parses completely (and SIGINT/SIGTERM remove their temporary file)."""
    target = tmp_path / "c.json"
    save_certificate(cert3, target)
    big = dict(cert3.to_dict(), padding=["x" * 1000] * 2000)  # ~2 MB: the write takes a while
    src = tmp_path / "big.json"
    src.write_text(json.dumps(big))
    script = (
        "import json, sys, signal\n"
        "signal.signal(signal.SIGTERM, signal.default_int_handler)\n"  # SIGTERM unwinds like SIGINT
        "from jaxdelay.certificate import atomic_write_text\n"
        f"text = open({str(src)!r}).read()\n"
        "print('ready', flush=True)\n"
        "while True:\n"
        f"    atomic_write_text({str(target)!r}, text)\n"
    )
    for k in range(2):
        p = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, stderr=subprocess.DEVNULL)
        assert p.stdout.readline().strip() == b"ready"
        time.sleep(0.05 + 0.07 * k)
        os.kill(p.pid, sig)
        p.wait(20)
        data = json.loads(target.read_text())  # never half a file
        assert data["gamma"] == cert3.gamma
        leftovers = [q.name for q in tmp_path.iterdir() if q.name not in ("c.json", "big.json")]
        if sig != signal.SIGKILL:
            assert leftovers == []
        else:  # kill -9 cannot run cleanup: a stray .c.json.*.tmp may remain, never the target itself
            assert all(n.startswith(".c.json.") and n.endswith(".tmp") for n in leftovers)
            for n in leftovers:
                (tmp_path / n).unlink()


def _interrupt_design_at(tmp_path, marker: str):
    """Run ``jaxdelay design paper:1 --out`` and send SIGINT once a progress line containing ``marker``
    appears on stderr (so the interrupt lands in a named phase whatever the machine's speed). Returns
    (exit code, stderr, whether the process was still running when signalled)."""
    out = tmp_path / "c.json"
    cmd = [sys.executable, "-m", "jaxdelay", "design", "paper:1", "--hmax", "1.21", "--d", "0.5", "--out", str(out)]
    p = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                         env={**os.environ, "PYTHONUNBUFFERED": "1"})
    seen, hit = [], False
    for line in p.stderr:
        seen.append(line)
        if marker in line:
            hit = True
            break
    # poll() reaps a finished child: a signal sent to an exited (zombie) child "succeeds" and is
    # lost, which is how an earlier harness came to report lost interrupts; without the marker stderr
    # ended (the child is exiting, poll() may still race it): nothing to interrupt
    alive = hit and p.poll() is None
    if alive:
        os.kill(p.pid, signal.SIGINT)
    rest = p.stderr.read()
    return p.wait(60), "".join(seen) + rest, alive


# the design's progress lines name the phase: a descent from the ray search's start, later the restart from another
# start ("[restart from start 3/3: …]" at h_max 1.21); a path without the line skips
@pytest.mark.parametrize("marker", ["ray search", "restart from start"])
def test_design_cli_interrupted_writes_nothing(tmp_path, marker):
    """SIGINT to a running ``jaxdelay design --out``, in the first descent and in a restart: exit 130,
    one line, no certificate, no temporary file."""
    code, err, alive = _interrupt_design_at(tmp_path, marker)
    if not alive:
        pytest.skip(f"design finished before {marker!r} could be interrupted")
    assert code == 130 and "Traceback" not in err, err[-2000:]
    assert err.rstrip().splitlines()[-1] == "error: interrupted", err[-2000:]
    assert list(tmp_path.iterdir()) == []


def _wait_until_numpy_is_loaded(pid, timeout=60.0):
    """Until the child maps NumPy's extension (imported by jaxdelay after its start-up handler is set):
    a SIGINT earlier, while Python itself imports ``site``, is the interpreter's ("Fatal Python error:
    init_import_site", exit 1), before any of jaxdelay runs; on a loaded machine 0.3 s landed there."""
    deadline = time.time() + timeout
    while time.time() < deadline:
        try:
            if "_multiarray_umath" in Path(f"/proc/{pid}/maps").read_text():
                return
        except OSError:
            return  # no /proc (not Linux) or the process ended: the test decides on what follows
        time.sleep(0.01)


@pytest.mark.parametrize("delay", [0.3, 1.5])
def test_sigint_during_start_up_is_one_line_and_130(tmp_path, delay):
    """SIGINT while the CLI imports (before any work): no traceback, exit 130, nothing written."""
    (tmp_path / "s.toml").write_text(SPEC)
    out = tmp_path / "o"
    p = subprocess.Popen([sys.executable, "-m", "jaxdelay", "sweep", str(tmp_path / "s.toml"), "--out", str(out),
                          "--workers", "1", "--no-progress", "--no-plot"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True, env={**os.environ, "JAXDELAY_SWEEP_TEST_DELAY": "2"})
    _wait_until_numpy_is_loaded(p.pid)
    time.sleep(delay)
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 130, (p.returncode, err)
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert "Traceback" not in err and lines[-1] == "error: interrupted", err
    if out.exists():
        assert not [q for q in out.iterdir() if "tmp" in q.name]


def test_interrupt_inside_a_gc_callback_is_kept_silently(capfd):
    """A SIGINT that lands in a gc callback (JAX registers one) cannot propagate: Python prints
    'Exception ignored ... Traceback'. The flag keeps it, and nothing is printed for it; another
    unraisable error is still reported."""
    import gc

    from jaxdelay import _interrupt

    old_sig, old_hook = signal.getsignal(signal.SIGINT), sys.unraisablehook
    reported = []

    def cb(phase, info):
        if phase == "start":
            _interrupt._handler(signal.SIGINT, None)

    try:
        sys.unraisablehook = lambda u: reported.append(u.exc_type)
        _interrupt.install()
        gc.callbacks.append(cb)
        try:
            gc.collect()
        finally:
            gc.callbacks.remove(cb)
        assert _interrupt.pending()
        assert capfd.readouterr().err == "" and reported == []

        def bad(phase, info):
            raise ValueError("reported")

        gc.callbacks.append(bad)
        try:
            gc.collect()
        finally:
            gc.callbacks.remove(bad)
        assert reported and set(reported) == {ValueError}
    finally:
        signal.signal(signal.SIGINT, old_sig)
        sys.unraisablehook = old_hook
        _interrupt._pending = False


def test_a_swallowed_interrupt_stops_the_next_sdp():
    """An interrupt lost in a C loop or gc callback leaves the flag set; the next SDP solve raises
    instead of letting a design run on for minutes (seen as a 60 s hang of ``jaxdelay design``)."""
    import cvxpy as cp

    from jaxdelay import _interrupt
    from jaxdelay.lmi import _solvers

    x = cp.Variable()
    prob = cp.Problem(cp.Minimize(x), [x >= 1])
    assert _solvers.solve(prob, ["CLARABEL"])[0] == "optimal"
    _interrupt._pending = True
    try:
        with pytest.raises(KeyboardInterrupt):
            _solvers.solve(prob, ["CLARABEL"])
    finally:
        _interrupt._pending = False


def test_the_program_runs_without_the_xla_eigen_pool_and_the_library_leaves_xla_alone(tmp_path):
    """`jaxdelay` (and its workers, by inheritance) run with --xla_cpu_multi_thread_eigen=false and
    jaxlib's default CPU pool (no PJRT_NPROC: the batched-LAPACK deadlock is removed in the library,
    jaxdelay/batched/lapack.py); `import jaxdelay` in a user's program leaves XLA_FLAGS and PJRT_NPROC as
    they were; a user's own setting wins."""
    probe = ("import os, sys; sys.argv[0] = {argv!r}; import jaxdelay; "
             "print(os.environ.get('XLA_FLAGS', ''), os.environ.get('PJRT_NPROC', '-'))")
    env = {k: v for k, v in os.environ.items() if k not in ("XLA_FLAGS", "JAXDELAY_XLA_MULTITHREAD", "PJRT_NPROC", "NPROC")}
    run = lambda argv, **extra: subprocess.run([sys.executable, "-c", probe.format(argv=argv)], capture_output=True,
                                               text=True, env={**env, **extra}, timeout=120).stdout.strip()
    from jaxdelay import _xla

    emitters = " --xla_cpu_use_fusion_emitters=false" if "use_fusion_emitters" in os.environ.get("XLA_FLAGS", "") else ""
    assert run("/usr/bin/jaxdelay") == f"--xla_cpu_multi_thread_eigen=false{emitters} -"
    assert run("user_script.py") == "-"
    assert run("/usr/bin/jaxdelay", XLA_FLAGS="--xla_cpu_multi_thread_eigen=true") == (
        f"--xla_cpu_multi_thread_eigen=true{emitters} -")
    assert run("/usr/bin/jaxdelay", PJRT_NPROC="3") == f"--xla_cpu_multi_thread_eigen=false{emitters} 3"
    both = "--xla_cpu_use_fusion_emitters=true --xla_cpu_multi_thread_eigen=true"
    assert run("/usr/bin/jaxdelay", XLA_FLAGS=both) == f"{both} -"   # the user's settings win
    assert _xla.jaxlib_knows("xla_cpu_multi_thread_eigen")           # a flag every jaxlib has is found
    assert not _xla.jaxlib_knows("xla_cpu_no_such_flag_in_any_jaxlib")
    assert run("/usr/bin/jaxdelay", JAXDELAY_XLA_MULTITHREAD="1") == "-"
