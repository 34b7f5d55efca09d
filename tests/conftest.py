# As the program does (jaxdelay/_xla.py), before JAX loads: no XLA intra-op Eigen pool (faster on batches of tiny
# matrices) and XLA's older CPU fusion emitters (2-4x quicker to compile; most of a fresh clone's suite is compiling).
import os
import sys
import time
from pathlib import Path

# the benchmarks (benchmarks/) belong to the checkout, not to the installed package: importable from the tests
_ROOT = str(Path(__file__).resolve().parents[1])
if _ROOT not in sys.path:
    sys.path.insert(0, _ROOT)

from jaxdelay import _xla

_xla.configure_program()

# The library never switches float64 on; the tests do, before anything traces.
import jax

jax.config.update("jax_enable_x64", True)

# Compiled code on disk, as the CLI does (the library leaves JAX's configuration alone).
from jaxdelay.cli._common import enable_compile_cache

enable_compile_cache()


import pytest


# Resident memory a test worker may keep between tests (MiB): the suite runs in two workers on a 2-core CI machine
# and must stay within 3 GB in all (issue 26); single tests add up to ~400 MiB on top while they run.
WORKER_MIB = 700


@pytest.fixture(autouse=True)
def _release_executables():
    """One process runs the whole suite and loads thousands of XLA executables, ~50 memory mappings and
    ~6 MiB of memory each: past vm.max_map_count (65530) the next load dies of a segmentation fault, and
    the two workers grew to 3.5 GB each. Between tests, empty JAX's staging caches once a worker holds
    WORKER_MIB, and drop the compiled executables if that is not enough or half of the mappings are used
    (jaxdelay._aot.release_if_crowded)."""
    yield
    from jaxdelay import _aot

    _aot.release_if_crowded(resident_mib=WORKER_MIB)


def _status_kb(field):
    with open("/proc/self/status", encoding="ascii") as f:
        for line in f:
            if line.startswith(field):
                return int(line.split()[1])
    return -1


_compiles = [0, 0.0]   # XLA compilations in this process and their seconds (for the memory log)


def _count_compile(event, seconds, **_):
    if event == "/jax/core/compile/backend_compile_duration":
        _compiles[0] += 1
        _compiles[1] += seconds


@pytest.fixture(autouse=True)
def _memory_log(request):
    """With ``JAXDELAY_TEST_MEMLOG=DIR``: one line per test in ``DIR/<worker>.tsv`` with the resident memory before,
    after and at its peak (``VmHWM``, reset before each test through ``/proc/self/clear_refs``), in MiB, the
    mappings held, the test's seconds, the XLA compilations it ran and their seconds, and the time it ended
    (tools/suite_memory.py)."""
    out = os.environ.get("JAXDELAY_TEST_MEMLOG")
    if not out:
        yield
        return
    if not getattr(_count_compile, "registered", False):
        jax.monitoring.register_event_duration_secs_listener(_count_compile)
        _count_compile.registered = True
    try:
        with open("/proc/self/clear_refs", "w", encoding="ascii") as f:
            f.write("5")
    except OSError:
        pass
    before, t0, c0 = _status_kb("VmRSS:"), time.perf_counter(), tuple(_compiles)
    yield
    from jaxdelay._xla import map_count

    row = (request.node.nodeid, before // 1024, _status_kb("VmRSS:") // 1024, _status_kb("VmHWM:") // 1024,
           map_count() or -1, round(time.perf_counter() - t0, 2), _compiles[0] - c0[0], round(_compiles[1] - c0[1], 2),
           round(time.time()))
    worker = os.environ.get("PYTEST_XDIST_WORKER", "main")
    with open(os.path.join(out, f"{worker}.tsv"), "a", encoding="utf-8") as f:
        f.write("\t".join(map(str, row)) + "\n")


@pytest.fixture
def cli(capsys):
    """Run ``jaxdelay ARGS...`` in-process: returns (exit code, stdout, stderr).

    Takes the arguments as separate values or as one list; each is passed as ``str``.
    """
    from jaxdelay.cli import main

    def run(*args):
        if len(args) == 1 and isinstance(args[0], (list, tuple)):
            args = args[0]
        with pytest.raises(SystemExit) as e:
            main([str(a) for a in args])
        out, err = capsys.readouterr()
        return e.value.code, out, err

    return run
