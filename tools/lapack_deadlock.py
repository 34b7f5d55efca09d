"""Reproducers of the jaxlib CPU thread-pool deadlock (jaxdelay/batched/lapack.py has the cause).

``--mode free``: one jitted computation with K independent batched LAPACK kernels (LU and complex eig
of 512 stacked 6 × 6 matrices), run ``iters`` times. XLA runs independent kernels concurrently; a
jaxlib 0.10 kernel whose batch is large enough splits it into tasks on the same pool and waits for
them, so when every pool thread is inside such a kernel the process hangs (no CPU used).
``--mode chain`` puts an optimisation barrier between consecutive LAPACK kernels.
``--mode library`` runs jaxdelay's own batched work instead, in the shapes where the hang was seen:
the norm design's objective (``vmap(value_and_grad)`` of ``hinf_norm`` over a population of loops),
``delay_margin`` and ``spectral_abscissa`` of 400 loops of order 4, ``iters`` times, with jaxdelay's
routing of batched LAPACK calls (jaxdelay/batched/lapack.py) as the library ships it.

    python tools/lapack_deadlock.py [--k 8] [--iters 200] [--mode free|chain|library] [--runs 5] [--timeout 90]

Each run is a fresh process with the default pool (``PJRT_NPROC`` and ``NPROC`` removed); a run that
does not finish within ``--timeout`` seconds is hung when it used no CPU for 3 s then, else slow.
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time

CHILD = r"""
import sys
import jax, jax.numpy as jnp
from jax import lax
jax.config.update("jax_enable_x64", True)
K, iters, mode = int(sys.argv[1]), int(sys.argv[2]), sys.argv[3]

@jax.jit
def f(M):
    outs, prev = [], jnp.zeros(())
    for k in range(K):
        A = M * (1.0 + 0.01 * k)
        if mode == "chain":
            prev, A = lax.optimization_barrier((prev, A))
        lu = jax.scipy.linalg.lu_factor(A)[0]
        if mode == "chain":
            lu, A = lax.optimization_barrier((lu, A))
        w = jnp.linalg.eigvals(A + 1j * k)
        prev = jnp.sum(jnp.abs(lu)) + jnp.sum(jnp.abs(w))
        outs.append(prev)
    return sum(outs)

M = jax.random.normal(jax.random.PRNGKey(0), (512, 6, 6))
for i in range(iters):
    f(M + i).block_until_ready()
"""


LIBRARY_CHILD = r"""
import sys
import jax, jax.numpy as jnp, numpy as np
jax.config.update("jax_enable_x64", True)
from jaxdelay import delay_margin, hinf_norm, spectral_abscissa
iters = int(sys.argv[2])
rng = np.random.default_rng(0)
K, n = 400, 4
A = rng.standard_normal((K, n, n)) - 2.5 * np.eye(n)
Ah = 0.4 * rng.standard_normal((K, n, n))
B, C, D = rng.standard_normal((K, n, 2)), rng.standard_normal((K, 2, n)), np.zeros((K, 2, 2))
vg = jax.jit(jax.vmap(jax.value_and_grad(lambda a, ah, b, c, d: hinf_norm(a, ah, b, c, d, 0.3))))
for i in range(iters):
    s = 1.0 + 1e-3 * i
    out = (vg(A * s, Ah, B, C, D), delay_margin(A * s, Ah), spectral_abscissa(A * s, Ah, np.full(K, 0.3)))
    jax.block_until_ready(out)
"""


def _thread_waits(pid: int) -> str:
    """How the process's threads wait, e.g. '22 futex_do_wait' (Linux /proc; '' where unreadable)."""
    counts: dict[str, int] = {}
    try:
        for t in os.listdir(f"/proc/{pid}/task"):
            with open(f"/proc/{pid}/task/{t}/wchan") as f:
                w = f.read().strip() or "running"
            counts[w] = counts.get(w, 0) + 1
    except OSError:
        return ""
    return ", ".join(f"{c} {w}" for w, c in sorted(counts.items(), key=lambda x: -x[1]))


def _cpu_ticks(pid: int) -> int | None:
    try:
        with open(f"/proc/{pid}/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
        return int(fields[11]) + int(fields[12])  # utime + stime
    except (OSError, IndexError, ValueError):
        return None


def run_once(k: int, iters: int, mode: str, timeout: float, env_extra: dict | None = None) -> tuple[str, float]:
    """('ok' | 'hung' | 'slow' | 'failed', seconds) of one fresh process. Past ``timeout`` a process that
    used no CPU in 3 s is hung (the deadlock: every thread waits); one still computing is slow."""
    env = {key: v for key, v in os.environ.items() if key not in ("PJRT_NPROC", "NPROC")}
    env.update(env_extra or {})
    t0 = time.monotonic()
    p = subprocess.Popen([sys.executable, "-c", LIBRARY_CHILD if mode == "library" else CHILD, str(k), str(iters), mode],
                         env=env,
                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        code = p.wait(timeout)
        return ("ok" if code == 0 else "failed"), time.monotonic() - t0
    except subprocess.TimeoutExpired:
        a = _cpu_ticks(p.pid)
        time.sleep(3.0)
        b = _cpu_ticks(p.pid)
        waits = _thread_waits(p.pid)
        p.kill()
        p.wait()
        hung = a is not None and a == b
        return ("hung" if hung else "slow") + (f" [{waits}]" if hung and waits else ""), time.monotonic() - t0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--k", type=int, default=8)
    ap.add_argument("--iters", type=int, default=200)
    ap.add_argument("--mode", choices=["free", "chain", "library"], default="free")
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--timeout", type=float, default=90.0)
    a = ap.parse_args(argv)
    results = [run_once(a.k, a.iters, a.mode, a.timeout) for _ in range(a.runs)]
    for i, (what, s) in enumerate(results, 1):
        print(f"run {i}: {what} ({s:.0f} s)")
    hung = sum(w.startswith("hung") for w, _ in results)
    print(f"{hung} of {a.runs} hung (mode {a.mode}, K = {a.k}, {a.iters} iterations, default pool)")
    return 1 if hung else 0


if __name__ == "__main__":
    sys.exit(main())
