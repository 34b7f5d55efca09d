"""The jaxlib CPU pool deadlock (jaxdelay/batched/lapack.py): reproducers of ``tools/lapack_deadlock.py``
run many times in fresh processes with jaxlib's default pool (``PJRT_NPROC`` removed). A run that stops
using CPU before it ends is the deadlock; one still computing at the timeout (a loaded machine) is not
counted as one. ``library`` mode runs this checkout's batched functions in the shapes that hung before
the routing (the norm design's vmapped value-and-gradient, delay margins, spectral abscissae); on the
code before it (commit 6efb7dd), 3 of 3 such runs hung within 243 s on the 2-core development machine
(every thread in futex_do_wait), and 3 of 3 finished with it (41–71 s). Slow: minutes."""
from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
TOOL = ROOT / "tools" / "lapack_deadlock.py"


def _tool():
    spec = importlib.util.spec_from_file_location("lapack_deadlock", TOOL)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _failures(results):
    return [r for r in results if r[0].startswith(("hung", "failed"))]


@pytest.mark.slow
def test_the_library_s_batched_work_never_hangs_with_the_default_pool():
    tool = _tool()
    results = [tool.run_once(0, 3, "library", timeout=600, env_extra={"PYTHONPATH": str(ROOT)}) for _ in range(6)]
    assert not _failures(results), results

