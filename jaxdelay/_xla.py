"""XLA settings for the jaxdelay program (the CLI and its worker processes), not for the library.

One setting, added only when the user has not set it (``JAXDELAY_XLA_MULTITHREAD=1`` skips it):
``--xla_cpu_multi_thread_eigen=false`` (in ``XLA_FLAGS``) runs XLA's CPU operations without its
intra-op Eigen parallelism. The batches here are many tiny matrices, where the pool's hand-offs
cost more than they win: :func:`jaxdelay.delay_margin` on 4096 loops ran 9× faster without it
(n = 2: 0.68 s → 0.075 s; n = 4: 18.3 s → 2.0 s, a loaded 2-core machine).

The CPU client's thread pool (``PJRT_NPROC``) is left at jaxlib's default. Earlier versions raised
it to 4 threads against a deadlock of jaxlib 0.10's batched LAPACK kernels, which wait on the pool
they run on; the library now never hands a kernel a batch that it would split over the pool
(:mod:`jaxdelay.batched.lapack`, where the cause is described), so no setting is needed, in the
program or in a user's process.
"""
from __future__ import annotations

import os

FLAG = "--xla_cpu_multi_thread_eigen=false"


def configure_program() -> bool:
    """Add :data:`FLAG` to ``XLA_FLAGS`` (inherited by worker processes).

    Must run before JAX is imported; returns whether anything was changed.
    """
    if os.environ.get("JAXDELAY_XLA_MULTITHREAD") == "1":
        return False
    changed = False
    flags = os.environ.get("XLA_FLAGS", "")
    if "xla_cpu_multi_thread_eigen" not in flags:
        os.environ["XLA_FLAGS"] = (flags + " " + FLAG).strip()
        changed = True
    return changed


# -- memory maps of loaded executables ------------------------------------------------------------
# XLA's CPU runtime maps every loaded executable into memory as ~50 separate mappings (measured with
# jaxlib 0.10.2: 40 small jitted functions add 2013 lines to /proc/self/maps; jax.clear_caches() gives
# them back). Linux caps a process's mappings (vm.max_map_count, 65530 by default), and when a new
# executable cannot be mapped XLA does not fail cleanly: the process dies of a segmentation fault while
# loading it (seen as a crash in compilation_cache.get_executable_and_time after ~1300 executables,
# the test suite's single process at 82 %). A process that compiles for many plants and shapes (the
# test suite, `jaxdelay reproduce`, `jaxdelay bench`) calls jaxdelay._aot.release_if_crowded() between units
# of work.

def map_count() -> int | None:
    """Lines of ``/proc/self/maps`` (the process's memory mappings); None where there is no such file."""
    try:
        with open("/proc/self/maps", "rb") as f:
            return sum(1 for _ in f)
    except OSError:
        return None


def map_limit() -> int | None:
    """``vm.max_map_count`` (Linux), None where it cannot be read."""
    try:
        with open("/proc/sys/vm/max_map_count", encoding="ascii") as f:
            return int(f.read().strip())
    except (OSError, ValueError):
        return None

