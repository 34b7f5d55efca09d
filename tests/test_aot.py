"""The exported-function cache (jaxdelay._aot): same bits as the jitted functions, never breaks a run."""
import os
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxdelay
from jaxdelay import _aot
from jaxdelay.batched import delay_margin, frozen_loops, hinf_norm_range, polytope_points, screen
from jaxdelay.batched._hinf_range import _range_batched, _range_cached
from jaxdelay.batched._margin import _margin_batched, _margin_cached
from jaxdelay.batched._screen import _frozen_cached, _frozen_loops, _tail, _tail_cached


@pytest.fixture
def cache(tmp_path):
    """A fresh, empty export cache in tmp_path for one test (the session's cache restored after)."""
    old = _aot.cache_dir()
    _aot.enable(tmp_path / "export")
    _aot.clear()
    before = dict(_aot.stats)
    yield tmp_path / "export", before
    _aot.clear()
    if old is None:
        _aot.disable()
    else:
        _aot.enable(old)


def _loops(seed=0, k=3):
    s = jaxdelay.load_system("paper:1")
    rng = np.random.default_rng(seed)
    F = rng.standard_normal((k, s.m, s.p)) * 0.5
    return s, F, frozen_loops(s, F, polytope_points(s.n_vertices, 2, 1, seed))


def _same(a, b):
    la, lb = jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b)
    assert len(la) == len(lb)
    for x, y in zip(la, lb):
        x, y = np.asarray(x), np.asarray(y)
        assert x.dtype == y.dtype and x.shape == y.shape
        np.testing.assert_array_equal(x, y)       # bit for bit (NaN == NaN here)


def _delta(before, key):
    return _aot.stats[key] - before[key]


def test_exported_functions_give_the_jitted_bits_from_memory_and_from_disk(cache):
    folder, before = cache
    for seed in (0, 1):
        s, F, cl = _loops(seed)
        delays = jnp.asarray(np.linspace(0.0, 0.8, 5))
        st = dict(grid=48, candidates=2, rounds=4, zoom=6, newton=3, chunk=16)
        A, Ah, B, C, D = cl.A, cl.Ah, cl.B, cl.C, cl.D
        dl = jnp.broadcast_to(delays, A.shape[:-2] + delays.shape)
        mats = {k: jnp.asarray(getattr(s, k)) for k in jaxdelay._system.MATRIX_NAMES}
        alpha = jnp.asarray(polytope_points(s.n_vertices, 2, 1, 0))
        cases = [(_range_cached, _range_batched, (A, Ah, B, C, D, dl), st),
                 (_margin_cached, _margin_batched, (A, Ah), dict(newton=3, chunk=16)),
                 (_frozen_cached, _frozen_loops, (mats, jnp.asarray(F), alpha), {}),
                 (_tail_cached, _tail, (jnp.asarray(np.random.default_rng(seed).uniform(0, 2, (3, 4))), None, None,
                                         jnp.asarray(0.7)), dict(H=5))]
        for cached, jitted, args, static in cases:
            want = jitted(*args, **static)
            _aot.clear()
            got = cached(*args, **static)         # exported now (or read from disk on the second seed)
            _same(got, want)
            assert type(got) is type(want)       # named tuples keep their type
            _aot.clear()
            _same(cached(*args, **static), want)  # read back from its file
    assert _delta(before, "exports") == 4         # one export per function and shape: the second seed reuses them
    assert _delta(before, "hits") >= 12
    assert _delta(before, "fallbacks") == 0
    assert len(list(folder.glob("*" + _aot.SUFFIX))) == 4


def test_public_functions_through_the_cache_match_the_library_default(cache):
    _, F, cl = _loops(2)
    h = np.linspace(0, 1.0, 4)
    on = (hinf_norm_range(cl.A, cl.Ah, cl.B, cl.C, cl.D, h, return_details=True), delay_margin(cl.A, cl.Ah),
          screen(jaxdelay.load_system("paper:1"), F, 0.5, n_delays=3))
    _aot.disable()
    off = (hinf_norm_range(cl.A, cl.Ah, cl.B, cl.C, cl.D, h, return_details=True), delay_margin(cl.A, cl.Ah),
           screen(jaxdelay.load_system("paper:1"), F, 0.5, n_delays=3))
    _same(on, off)


@pytest.mark.parametrize("damage", ["garbage", "truncated", "payload", "empty"])
def test_a_damaged_cache_file_never_breaks_a_call(cache, damage):
    folder, before = cache
    _, _, cl = _loops(3)
    want = _margin_batched(cl.A, cl.Ah, newton=3, chunk=8)
    _same(_margin_cached(cl.A, cl.Ah, newton=3, chunk=8), want)
    key = _aot._key("_margin_batched", (cl.A, cl.Ah), dict(newton=3, chunk=8))
    path = _aot._path("_margin_batched", key)
    data = path.read_bytes()
    bad = {"garbage": b"\x00not a jax export\xff" * 50, "truncated": data[: len(data) // 2],
           "payload": data[:-100] + bytes(100), "empty": b""}[damage]
    path.write_bytes(bad)
    _aot.clear()
    _same(_margin_cached(cl.A, cl.Ah, newton=3, chunk=8), want)
    assert _aot._read(path, key) is not None    # rewritten by a fresh export
    _aot.clear()
    hits = _aot.stats["hits"]
    _same(_margin_cached(cl.A, cl.Ah, newton=3, chunk=8), want)   # the rewritten file loads
    assert _aot.stats["hits"] == hits + 1


def test_a_foreign_but_valid_export_in_the_file_falls_back_to_jit(cache, monkeypatch):
    """A file that deserializes but holds another function (wrong argument structure) still runs
    the right computation: the call fails and the jitted function answers."""
    folder, before = cache
    _, _, cl = _loops(4)
    want = _margin_batched(cl.A, cl.Ah, newton=3, chunk=8)
    other = jax.export.export(jax.jit(lambda x: x + 1.0))(jax.ShapeDtypeStruct((2,), jnp.float64))
    key = _aot._key("_margin_batched", (cl.A, cl.Ah), dict(newton=3, chunk=8))
    _aot._write(_aot._path("_margin_batched", key), key, other.serialize())
    _aot.clear()
    _same(_margin_cached(cl.A, cl.Ah, newton=3, chunk=8), want)
    assert _delta(before, "fallbacks") == 1


def test_export_failure_falls_back_to_jit(cache, monkeypatch):
    folder, before = cache

    def boom(*a, **k):
        raise ModuleNotFoundError("No module named 'flatbuffers'")
    monkeypatch.setattr(jax.export, "export", boom)
    _, _, cl = _loops(5)
    want = _margin_batched(cl.A, cl.Ah, newton=3, chunk=8)
    _same(_margin_cached(cl.A, cl.Ah, newton=3, chunk=8), want)
    assert _delta(before, "fallbacks") >= 1 and not list(folder.glob("*" + _aot.SUFFIX))


def test_unwritable_cache_folder_still_runs(tmp_path):
    old = _aot.cache_dir()
    blocker = tmp_path / "file"
    blocker.write_text("x")
    try:
        _aot.enable(blocker / "export")     # cannot be created: a file is in the way
        _aot.clear()
        _, _, cl = _loops(6)
        _same(_margin_cached(cl.A, cl.Ah, newton=3, chunk=8), _margin_batched(cl.A, cl.Ah, newton=3, chunk=8))
    finally:
        _aot.clear()
        _aot.enable(old) if old else _aot.disable()


def test_gradients_and_traces_bypass_the_export(cache):
    """Under jax.grad / jax.jit / jax.vmap of a caller the plain jitted function runs (an export is
    never differentiated), with the values and gradients of the library without the cache."""
    folder, before = cache
    s = jaxdelay.load_system("paper:2")
    F0 = jnp.asarray([[-10.0, 1.0]])       # a finite delay margin (8.9), so its gradient is not 0

    def norm(F):
        cl = frozen_loops(s, F, np.eye(1))
        return hinf_norm_range(cl.A, cl.Ah, cl.B, cl.C, cl.D, jnp.asarray([0.2, 0.3])).max()

    def margin(F):
        cl = frozen_loops(s, F, np.eye(1))
        return delay_margin(cl.A, cl.Ah).min()

    on = [jax.grad(norm)(F0), jax.grad(margin)(F0), jax.jit(norm)(F0), jax.vmap(margin)(jnp.stack([F0, 2 * F0]))]
    assert _delta(before, "exports") == 0 and _delta(before, "hits") == 0
    _aot.disable()
    off = [jax.grad(norm)(F0), jax.grad(margin)(F0), jax.jit(norm)(F0), jax.vmap(margin)(jnp.stack([F0, 2 * F0]))]
    _same(on, off)
    assert np.all(np.isfinite(np.asarray(on[0]))) and np.any(np.asarray(on[1]) != 0)


def test_key_changes_with_shapes_statics_and_dtypes():
    a = jnp.zeros((3, 2, 2))
    k = _aot._key("f", (a,), {"newton": 3})
    assert k != _aot._key("f", (jnp.zeros((4, 2, 2)),), {"newton": 3})
    assert k != _aot._key("f", (a,), {"newton": 2})
    assert k != _aot._key("f", (a.astype(jnp.float32),), {"newton": 3})
    assert k != _aot._key("g", (a,), {"newton": 3})
    assert k == _aot._key("f", (np.zeros((3, 2, 2)),), {"newton": 3})


def test_the_library_leaves_the_cache_off_and_the_cli_opt_outs(tmp_path):
    """Importing jaxdelay turns nothing on; the CLI's enable_compile_cache puts the export cache
    beside the compilation cache, and JAXDELAY_EXPORT_CACHE=0 or a switched-off compilation cache
    keep it off; it keeps every compilation (minimum compile time 0), in a folder set with
    JAX_COMPILATION_CACHE_DIR too unless the user set that minimum."""
    code = ("import jax, jaxdelay; from jaxdelay import _aot; import jaxdelay.batched; r = [_aot.cache_dir()];"
            "from jaxdelay.cli._common import enable_compile_cache as e; e(); r.append(_aot.cache_dir());"
            "print(repr(r), jax.config.jax_compilation_cache_dir, jax.config.jax_persistent_cache_min_compile_time_secs,"
            " sep='|')")
    env = {k: v for k, v in os.environ.items() if not k.startswith(("JAX_", "JAXDELAY_EXPORT"))}
    env["HOME"] = str(tmp_path)

    def run(**extra):
        out = subprocess.run([sys.executable, "-c", code], env={**env, **extra}, capture_output=True, text=True,
                             timeout=120, cwd=os.path.dirname(os.path.dirname(jaxdelay.__file__)))
        assert out.returncode == 0, out.stderr
        return out.stdout.strip().split("|")

    r = run()
    assert r[0] == f"[None, '{tmp_path}/.cache/jaxdelay/export']"
    assert os.path.dirname(r[1]) == f"{tmp_path}/.cache/jaxdelay/xla"   # …/xla/<machine>
    assert run(JAXDELAY_EXPORT_CACHE="0")[0] == "[None, None]"
    assert run(JAX_ENABLE_COMPILATION_CACHE="false")[0] == "[None, None]"
    assert r[2] == "0.0"
    mine = run(JAX_COMPILATION_CACHE_DIR=str(tmp_path / "mine"))
    assert mine[0] == f"[None, '{tmp_path}/mine-jaxdelay-export']"
    assert mine[1:] == [str(tmp_path / "mine"), "0.0"]          # the user's folder, every compilation kept
    # a minimum the user set stays theirs
    assert run(JAX_COMPILATION_CACHE_DIR=str(tmp_path / "mine"), JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS="2")[2] == "2.0"


def test_entries_of_another_package_source_are_evicted(cache, monkeypatch):
    """After an edit (another source hash) the first export of a function removes that function's entries
    from the old source, and only those: another shape of the current source and other functions stay."""
    folder, _ = cache
    _, _, cl3 = _loops(3, k=3)
    _, _, cl2 = _loops(4, k=2)
    monkeypatch.setattr(_aot, "_source", "old-source")
    _margin_cached(cl3.A, cl3.Ah, newton=3, chunk=8)
    (folder / f"_margin_batched_other-{'0' * 12}-{'1' * 32}{_aot.SUFFIX}").write_bytes(b"another function")
    old = sorted(p.name for p in folder.glob("_margin_batched-*"))
    assert len(old) == 1
    monkeypatch.setattr(_aot, "_source", "new-source")
    _aot.clear()
    _margin_cached(cl3.A, cl3.Ah, newton=3, chunk=8)
    _margin_cached(cl2.A, cl2.Ah, newton=3, chunk=8)
    now = sorted(p.name for p in folder.glob("_margin_batched-*"))
    assert len(now) == 2 and old[0] not in now
    assert all(p.startswith(f"_margin_batched-{_aot._source_tag()}-") for p in now)
    assert (folder / f"_margin_batched_other-{'0' * 12}-{'1' * 32}{_aot.SUFFIX}").exists()
