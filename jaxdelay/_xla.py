"""XLA settings for the jaxdelay program (the CLI and its worker processes), not for the library.

Two settings in ``XLA_FLAGS``, each added only when the user has not set that flag
(``JAXDELAY_XLA_MULTITHREAD=1`` skips both):

- ``--xla_cpu_multi_thread_eigen=false`` runs XLA's CPU operations without its intra-op Eigen
  parallelism. The batches here are many tiny matrices, where the pool's hand-offs cost more than
  they win: :func:`jaxdelay.delay_margin` on 4096 loops ran 9× faster without it (n = 2: 0.68 s →
  0.075 s; n = 4: 18.3 s → 2.0 s, a loaded 2-core machine).
- ``--xla_cpu_use_fusion_emitters=false`` compiles with XLA's older CPU fusion code generation, which
  is 2–4× quicker to compile the package's large programs and runs them as fast (measured with jaxlib
  0.10.2 on 16 three-state loops, side by side, fresh caches: the delay margin's first call 19.1–28.4 s
  → 8.9–11.1 s, :func:`jaxdelay.batched.hinf_norm_range`'s 40–45 s → 22–24 s, and 800 loops then
  41–42 s → 27–36 s; values equal to 1e-12). A first run of the program mostly compiles, so this is its
  start-up. An unknown flag in ``XLA_FLAGS`` is fatal to XLA, so it is added only where the installed
  jaxlib's library names it (:func:`jaxlib_knows`), and only for jaxlib 0.5–0.10 (:data:`EMITTERS_JAXLIB`):
  looking for a name that is not there reads the whole 330 MB library (seconds), and a later jaxlib may
  have retired the older emitters.

The CPU client's thread pool (``PJRT_NPROC``) is left at jaxlib's default. Earlier versions raised
it to 4 threads against a deadlock of jaxlib 0.10's batched LAPACK kernels, which wait on the pool
they run on; the library now never hands a kernel a batch that it would split over the pool
(:mod:`jaxdelay.batched.lapack`, where the cause is described), so no setting is needed, in the
program or in a user's process.
"""
from __future__ import annotations

import os

FLAG = "--xla_cpu_multi_thread_eigen=false"
EMITTERS_FLAG = "--xla_cpu_use_fusion_emitters=false"
EMITTERS_JAXLIB = ((0, 5), (0, 11))   # jaxlib versions [from, to) for which EMITTERS_FLAG is looked for


def _jaxlib_version() -> tuple[int, ...] | None:
    from importlib import metadata

    try:
        return tuple(int(p) for p in metadata.version("jaxlib").split(".")[:2])
    except (metadata.PackageNotFoundError, ValueError):
        return None


def jaxlib_knows(name: str) -> bool:
    """Whether the installed jaxlib's XLA library contains the flag name ``name`` (without importing jaxlib).

    XLA ends the process on an unknown flag in ``XLA_FLAGS``; a flag's name is in the library that defines it.
    """
    import importlib.util
    import mmap

    try:
        spec = importlib.util.find_spec("jaxlib")
    except (ImportError, ValueError):
        return False
    if spec is None or not spec.submodule_search_locations:
        return False
    needle = name.encode()
    for folder in spec.submodule_search_locations:
        try:
            libs = [os.path.join(folder, f) for f in os.listdir(folder) if "jax_common" in f or "xla_extension" in f]
        except OSError:
            continue
        for path in libs:
            try:
                with open(path, "rb") as f, mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ) as m:
                    if m.find(needle) >= 0:
                        return True
            except (OSError, ValueError):
                continue
    return False


def configure_program() -> bool:
    """Add :data:`FLAG` and, where jaxlib has it, :data:`EMITTERS_FLAG` to ``XLA_FLAGS`` (inherited by worker
    processes).

    Must run before JAX is imported; returns whether anything was changed.
    """
    if os.environ.get("JAXDELAY_XLA_MULTITHREAD") == "1":
        return False
    flags = os.environ.get("XLA_FLAGS", "")
    add = []
    if "xla_cpu_multi_thread_eigen" not in flags:
        add.append(FLAG)
    version = _jaxlib_version()
    if ("xla_cpu_use_fusion_emitters" not in flags and version is not None
            and EMITTERS_JAXLIB[0] <= version < EMITTERS_JAXLIB[1] and jaxlib_knows("xla_cpu_use_fusion_emitters")):
        add.append(EMITTERS_FLAG)
    if add:
        os.environ["XLA_FLAGS"] = " ".join([flags, *add]).strip()
    return bool(add)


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


def resident_mib() -> float | None:
    """Resident memory of this process in MiB (``VmRSS`` of ``/proc/self/status``); None where there is none."""
    try:
        with open("/proc/self/status", encoding="ascii") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) / 1024
    except (OSError, ValueError):
        pass
    return None


def trim_heap() -> bool:
    """Hand the C heap's free pages back to the system (glibc's ``malloc_trim``); False where there is none.

    XLA frees an executable's memory into the C heap, which keeps it: a process that dropped hundreds of
    executables still shows them in its resident memory until the heap is trimmed (measured: 150 small
    executables took a process from 155 MiB to 1093 MiB; 1089 MiB after ``jax.clear_caches()``, 298 MiB after this).
    """
    import ctypes

    try:
        trim = ctypes.CDLL(None).malloc_trim
    except (OSError, AttributeError):
        return False
    trim(0)
    return True


def map_limit() -> int | None:
    """``vm.max_map_count`` (Linux), None where it cannot be read."""
    try:
        with open("/proc/sys/vm/max_map_count", encoding="ascii") as f:
            return int(f.read().strip())
    except (OSError, ValueError):
        return None

