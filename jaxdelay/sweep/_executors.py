"""Where the columns run: in this process, in local worker processes, or on a Dask cluster.

Each executor has ``submit(fn, *args) -> concurrent.futures.Future``, ``slots`` (how many tasks
to keep in flight) and ``close()``; the coordinator waits on the futures with
``concurrent.futures.wait``, so all three look the same to it.
"""
from __future__ import annotations

import concurrent.futures as cf
import multiprocessing as mp
import os

from ..errors import InputError

_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


class SerialExecutor:
    """Runs each task at submission, in this process (``--workers 1``)."""

    name = "serial"
    slots = 1

    def submit(self, fn, *args):
        f = cf.Future()
        f.set_result(fn(*args))
        return f

    def close(self):
        pass

    def warm_up(self):
        pass

    def describe(self) -> str:
        return "1 worker (this process)"


class LocalExecutor:
    """N workers on this machine: this process (already warm: imports done, JAX compiled) plus
    N − 1 spawned worker processes (one BLAS thread each).

    The coordinator would otherwise only wait; running one column itself also hides the start-up
    of the spawned workers (imports, first cvxpy compilation), which on small sweeps costs more
    than a second process wins. The column given to this process runs in the main thread when
    the coordinator calls :meth:`run_local`, just before it waits on the others (no second
    thread: JAX and cvxpy are then never used concurrently in one process). Columns the spawned
    workers finish meanwhile are written as soon as it returns.
    """

    name = "local"

    def __init__(self, workers: int):
        from ._work import init_local_worker

        self.slots = int(workers)
        self._local = None          # (future, fn, args) waiting for run_local
        for k in _THREAD_VARS:      # one BLAS thread per spawned worker: no oversubscription
            os.environ.setdefault(k, "1")
        # JAX keeps its threads: a chain head (a cold design, the random start search in JAX) runs alone.
        self.pool = cf.ProcessPoolExecutor(max_workers=self.slots - 1, mp_context=mp.get_context("spawn"),
                                           initializer=init_local_worker, initargs=(os.getpid(), _compile_cache(), _export_cache()))

    def submit(self, fn, *args):
        if self._local is None:
            f = cf.Future()
            self._local = (f, fn, args)
            return f
        return self.pool.submit(fn, *args)

    def run_local(self):
        """Run the column given to this process, if any (blocking, in this thread)."""
        if self._local is None:
            return
        f, fn, args = self._local
        try:
            res = fn(*args)
        except Exception as e:  # noqa: BLE001 - delivered through the future, like a worker's
            self._local = None
            f.set_exception(e)
            return
        self._local = None
        f.set_result(res)

    def warm_up(self):
        """Start every spawned worker and let it import the SDP stack in the background."""
        from ._work import warm_up
        for _ in range(self.slots - 1):
            self.pool.submit(warm_up)

    def close(self):
        self._local = None
        self.pool.shutdown(wait=True, cancel_futures=True)

    def describe(self) -> str:
        return f"{self.slots} local workers (this process and {self.slots - 1} spawned)"


def _export_cache() -> str | None:
    """This process's exported-function cache folder (``jaxdelay._aot``), for the spawned workers."""
    from .. import _aot
    return _aot.cache_dir()


def _compile_cache() -> tuple | None:
    """This process's persistent JAX compilation cache (folder, minimum compile time), for the
    spawned workers: JAX's configuration is not inherited, and a worker without the cache compiles
    every batched function again (seconds each)."""
    try:
        import jax
        d = jax.config.jax_compilation_cache_dir
        return (d, jax.config.jax_persistent_cache_min_compile_time_secs) if d else None
    except Exception:  # noqa: BLE001 - an optimisation only
        return None


class DaskExecutor:
    """Tasks on an existing Dask distributed cluster (``--scheduler ADDRESS``); needs ``jaxdelay[dask]``."""

    name = "dask"

    def __init__(self, address: str, workers: int | None = None):
        try:
            from distributed import Client
        except ImportError:
            raise InputError("Dask distributed is not installed; pip install 'jaxdelay[dask]'", field="--scheduler") from None
        try:
            self.client = Client(address, timeout=os.environ.get("JAXDELAY_DASK_TIMEOUT", "10s"))
        except (OSError, TimeoutError) as e:
            raise InputError(f"cannot connect to the Dask scheduler at {address!r} ({e.__class__.__name__}: {e})",
                             field="--scheduler") from None
        total = sum(self.client.nthreads().values()) or 1
        self.slots = int(workers) if workers else total
        self.executor = self.client.get_executor(pure=False)
        self.address = address

    def submit(self, fn, *args):
        return self.executor.submit(fn, *args)

    def warm_up(self):
        pass

    def close(self):
        try:
            self.executor.shutdown(wait=False)
        finally:
            self.client.close()

    def describe(self) -> str:
        return f"Dask cluster at {self.address} ({self.slots} tasks in flight)"


def make_executor(workers: int | None, scheduler: str | None):
    if scheduler:
        return DaskExecutor(scheduler, workers)
    n = default_workers() if workers is None else int(workers)
    if n < 1:
        raise InputError(f"must be >= 1, got {n}", field="--workers")
    return SerialExecutor() if n == 1 else LocalExecutor(n)


def default_workers() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover
        return max(1, os.cpu_count() or 1)
