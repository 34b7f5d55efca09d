"""The program's persistent compilation cache (jaxdelay._xla_cache): whole files with a checksum, one
folder per machine kind; a damaged entry is a miss, never bytes handed to XLA."""
import os
import subprocess
import sys

import pytest

from jaxdelay import _xla_cache

_CODE = """
import sys, jax, jax.numpy as jnp
jax.config.update("jax_enable_x64", True)
from jaxdelay import _xla_cache
print("installed", _xla_cache.install(sys.argv[1], 0.0))
f = jax.jit(lambda a: jnp.linalg.solve(a, jnp.ones(a.shape[0])) + jnp.sin(a).sum())
a = jnp.array([[4.0, 1.0], [2.0, 3.0]])
print("value", repr(float(f(a)[0])))
"""


def _run(folder, env=None):
    out = subprocess.run([sys.executable, "-c", _CODE, str(folder)], capture_output=True, text=True, timeout=180,
                         env={**os.environ, **(env or {})})
    assert out.returncode == 0, out.stderr[-2000:]
    lines = dict(line.split(" ", 1) for line in out.stdout.split("\n") if line)
    return lines["installed"], float(lines["value"])


def _entries(folder):
    return sorted(p for p in os.listdir(folder) if p.endswith(_xla_cache.SUFFIX))


def test_entries_are_whole_checksummed_files_and_damage_is_a_miss(tmp_path):
    import numpy as np

    expected = float(np.linalg.solve([[4.0, 1.0], [2.0, 3.0]], [1.0, 1.0])[0] + np.sin([[4.0, 1.0], [2.0, 3.0]]).sum())
    folder = tmp_path / "xla"
    installed, v = _run(folder)
    assert installed == "True" and v == pytest.approx(expected, rel=1e-14)
    files = _entries(folder)
    assert files, "nothing was cached"
    assert not [p for p in os.listdir(folder) if p.endswith(".tmp")]      # written, then renamed
    for name in files:
        data = (folder / name).read_bytes()
        assert data.startswith(_xla_cache.FORMAT) and _xla_cache._unwrap(data) is not None

    # every way a file can be damaged: truncated (a killed writer), zero bytes, a flipped byte, JAX's own format
    damages = [lambda b: b[: len(b) // 2], lambda b: b"", lambda b: b[:-1] + bytes([b[-1] ^ 0xFF]),
               lambda b: _xla_cache._unwrap(b)]
    for damage in damages:
        for name in files:
            p = folder / name
            p.write_bytes(damage(p.read_bytes()) if p.stat().st_size else b"")
        installed, v = _run(folder)
        assert v == pytest.approx(expected, rel=1e-14)
        for name in _entries(folder):   # replaced by whole entries
            assert _xla_cache._unwrap((folder / name).read_bytes()) is not None


def test_unwrap_refuses_what_it_did_not_write():
    payload = b"\x00\x01executable bytes"
    import hashlib

    good = _xla_cache.FORMAT + hashlib.sha256(payload).hexdigest().encode() + b"\n" + payload
    assert _xla_cache._unwrap(good) == payload
    assert _xla_cache._unwrap(good[:-1]) is None
    assert _xla_cache._unwrap(good.replace(b"\n", b" ", 2)) is None
    assert _xla_cache._unwrap(payload) is None
    assert _xla_cache._unwrap(b"") is None


def test_machine_folder_depends_on_the_pool_size(tmp_path, monkeypatch):
    monkeypatch.setenv("PJRT_NPROC", "4")
    a = _xla_cache.machine_dir(tmp_path)
    monkeypatch.setenv("PJRT_NPROC", "16")
    b = _xla_cache.machine_dir(tmp_path)
    assert a != b and os.path.dirname(a) == os.path.dirname(b) == str(tmp_path)
    assert _xla_cache.machine_dir(tmp_path) == b     # stable


def test_the_tests_run_on_the_whole_file_cache():
    """conftest enables the cache as the CLI does: this process's cache is the whole-file one."""
    assert _xla_cache.installed()


def test_released_executables_give_their_memory_maps_back():
    """~50 mappings per loaded executable (the reason for jaxdelay._aot.release_if_crowded); releasing
    the caches gives them back and the functions still compute the same values."""
    code = """
import jax, jax.numpy as jnp
from jaxdelay import _aot, _xla
f = lambda a: jnp.linalg.solve(a, jnp.ones(a.shape[0])).sum() + jnp.sin(a).sum()
before = _xla.map_count()
vals = [float(jax.jit(f)(jnp.ones((k, k)) + 3 * jnp.eye(k))) for k in range(2, 10)]
loaded = _xla.map_count()
print(_aot.release_if_crowded(1.0), _aot.release_if_crowded(0.0))
after = _xla.map_count()
again = [float(jax.jit(f)(jnp.ones((k, k)) + 3 * jnp.eye(k))) for k in range(2, 10)]
print(before, loaded, after, vals == again)
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    flags, counts = out.stdout.strip().split("\n")[-2:]
    assert flags == "False True"     # not crowded at fraction 1, crowded at 0
    before, loaded, after, same = counts.split()
    before, loaded, after = int(before), int(loaded), int(after)
    assert loaded - before > 8 * 10                        # many mappings per executable
    assert after - before < (loaded - before) / 2          # most of them given back
    assert same == "True"


def test_memory_release_keeps_the_executables_of_live_functions():
    """What a compiled function adds to the resident memory sits mostly in JAX's staging caches and in the C heap:
    trim_staging gives most of it back without unloading the function's executables (its calls compile nothing
    again), and release_if_crowded acts on resident memory only above the bound it is given."""
    code = """
import jax, jax.numpy as jnp
from jaxdelay import _aot, _xla
g = jax.jit(lambda x: (jnp.tanh(x @ x.T + jnp.sin(x)) @ x).sum())
xs = [jnp.ones((k, 3)) @ jnp.ones((3, k)) for k in range(2, 32)]
g(xs[0]); _xla.trim_heap()
base = _xla.resident_mib()
vals = [float(g(x)) for x in xs]
grown = _xla.resident_mib()
print(_aot.release_if_crowded(1.0, resident_mib=1e9), _xla.trim_heap())
size = g._cache_size()
print(_aot.trim_staging())
trimmed = _xla.resident_mib()
again = [float(g(x)) for x in xs]
print(base, grown, trimmed, size, g._cache_size(), vals == again)
print(_aot.release_if_crowded(1.0, resident_mib=1.0), g._cache_size())
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    first, staged, counts, last = out.stdout.strip().split("\n")[-4:]
    not_crowded, has_trim = first.split()
    assert not_crowded == "False"                 # 1e9 MiB: nothing to do
    if has_trim != "True" or staged != "True":
        pytest.skip("no glibc malloc_trim or no jax._src.util.clear_all_caches here")
    base, grown, trimmed, size, size_after, same = counts.split()
    base, grown, trimmed = float(base), float(grown), float(trimmed)
    assert grown - base > 30                       # 30 executables: several MiB each
    assert trimmed - base < 0.6 * (grown - base)   # most of it given back
    assert int(size) == int(size_after) >= 30        # every shape still compiled: nothing was unloaded
    assert same == "True"
    released, size_released = last.split()
    assert released == "True" and int(size_released) == 0   # above 1 MiB: the executables go too
