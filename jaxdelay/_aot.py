"""An on-disk cache of *exported* (traced and lowered) JAX functions, for the jaxdelay program.

JAX's persistent compilation cache (switched on by the CLI, :func:`jaxdelay.cli._common.enable_compile_cache`)
skips XLA's compilation only: every process still traces each jitted function and lowers it to
StableHLO before it can look the executable up. For the sweep's large batched functions (the start
search's screens, the designed loop's norm and margins) that is most of a run's JAX overhead: on
Example 2, 1.5 s of tracing and 0.8 s of lowering of :func:`~jaxdelay.batched._hinf_range._range_batched`
alone, for 0.5 s of loading its executables. Here the traced and lowered function is kept
(``jax.export``, serialized to bytes), and a later process deserializes it (milliseconds) and
calls it through ``jax.jit(exported.call)``, whose lowering only embeds the stored module; XLA's
compilation is then served by the persistent cache as before. The executable is compiled from the
same StableHLO, so results are the same bits.

Off unless :func:`enable` is called (the CLI does, beside the compilation cache; the library leaves
a user's process alone). A cached function (:func:`cached`) runs the exported version only for
concrete arrays: under a trace (``jax.jit``, ``jax.grad``, ``jax.vmap`` of a caller) it is the plain
jitted function, so differentiation never goes through an export. Any failure (no ``flatbuffers``
module, a file that is corrupt, truncated, or from another JAX) falls back to the jitted function
and, where it can, rewrites the file: the cache can never break a run.

Key of an entry: the function's name, the tree structure, shapes, dtypes and weak types of its
arguments, its static arguments, the JAX and jaxlib versions, jaxdelay's version and a hash of the
package's source, the float64 flag and the platform. A file holds a header (format, the key, a
SHA-256 of the payload) and the serialized export.
"""
from __future__ import annotations

import contextlib
import functools
import hashlib
import os
import threading
from pathlib import Path

from ._xla_cache import switched_off

FORMAT = b"jaxdelay.export/1\n"
SUFFIX = ".jaxexport"

_dir: Path | None = None
_lock = threading.Lock()
_calls: dict = {}        # (name, tree, avals, statics, x64) -> jitted call of the exported function (None: plain jit)
_source: str | None = None
_registered = False
stats = {"hits": 0, "exports": 0, "fallbacks": 0}   # disk loads, new exports, errors that fell back


def enable(path) -> None:
    """Keep exported functions in folder ``path`` (created when first written)."""
    global _dir
    _dir = Path(path)


def disable() -> None:
    global _dir
    _dir = None
    clear()


def clear() -> None:
    """Forget the functions loaded in this process (the files stay)."""
    with _lock:
        _calls.clear()


@contextlib.contextmanager
def suspended():
    """Inside the block, cached functions run their plain ``jax.jit`` (nothing read or written), and every
    trace is fresh: JAX's caches and this module's loaded calls are emptied on entry and on exit. For a
    baseline traced differently from what the cache holds (``jaxdelay.batched.lapack.unrouted``)."""
    import jax

    global _dir
    old = _dir
    clear()
    jax.clear_caches()
    _dir = None
    try:
        yield
    finally:
        _dir = old
        clear()
        jax.clear_caches()


def cache_dir() -> str | None:
    """The folder in use, None when off."""
    return str(_dir) if _dir is not None else None


def default_dir(compile_dir: str | None) -> str | None:
    """Where :func:`enable` points beside the persistent compilation cache: ``JAXDELAY_EXPORT_CACHE``
    if set (``0``/``off``/empty: no cache), else the sibling ``export`` of jaxdelay's own
    ``…/jaxdelay/xla`` folder (or of its per-machine subfolder), else ``export-jaxdelay`` beside a user's compilation cache.
    None (no export cache) when there is no compilation cache."""
    env = os.environ.get("JAXDELAY_EXPORT_CACHE")
    if env is not None:
        return None if switched_off(env) else env
    if not compile_dir:
        return None
    p = Path(compile_dir)
    if p.name == "xla" and p.parent.name == "jaxdelay":
        return str(p.parent / "export")
    if p.parent.name == "xla" and p.parent.parent.name == "jaxdelay":   # the CLI's …/xla/<machine> folder
        return str(p.parent.parent / "export")
    return str(p.parent / f"{p.name}-jaxdelay-export")


def cached(jitted, name: str | None = None):
    """``jitted`` (a ``jax.jit`` function; static arguments by keyword) through the export cache."""
    fname = name or getattr(jitted, "__name__", "fn")

    @functools.wraps(jitted)
    def call(*args, **static):
        if _dir is None:
            return jitted(*args, **static)
        fast, f = _lookup(jitted, fname, args, static)
        if f is not None:
            try:
                return f(*args)
            except Exception:  # noqa: BLE001 - e.g. an incompatible module: never worse than plain jit
                stats["fallbacks"] += 1
                _calls[fast] = None
        return jitted(*args, **static)

    def resolve(*args, **static):
        """A callable of the positional arguments alone, for calls with arguments of these shapes and types and
        this ``static``: the exported function's call when the cache is on (its key computed once, here, not at
        every call: ~0.1 ms a call, the cost of a small jitted function), else the jitted function."""
        f = _lookup(jitted, fname, args, static)[1] if _dir is not None else None
        if f is None:
            return functools.partial(jitted, **static)

        live = [f]   # as in call: after one failure the exported function is not tried again

        def bound(*a):
            if live[0] is not None:
                try:
                    return live[0](*a)
                except Exception:  # noqa: BLE001 - as in call: never worse than plain jit
                    stats["fallbacks"] += 1
                    live[0] = None
            return jitted(*a, **static)
        return bound

    call.jitted = jitted
    call.resolve = resolve
    return call


def _lookup(jitted, name, args, static):
    """(in-memory key, the exported function's call or None) for concrete arrays; (None, None)
    under a trace or for arguments that are not arrays."""
    import jax

    try:
        leaves, tree = jax.tree_util.tree_flatten(args)
        if any(isinstance(x, jax.core.Tracer) or not (hasattr(x, "dtype") and hasattr(x, "shape")) for x in leaves):
            return None, None
        fast = (name, tree, tuple(_aval(x) for x in leaves), tuple(sorted(static.items())),
                bool(jax.config.jax_enable_x64))
        hash(fast)
    except Exception:  # noqa: BLE001
        return None, None
    if fast not in _calls:
        with _lock:
            if fast not in _calls:
                try:
                    key = _key(name, args, static)
                except Exception:  # noqa: BLE001
                    _calls[fast] = None
                else:
                    _calls[fast] = _load_or_export(jitted, name, key, args, static)
    return fast, _calls[fast]


def _aval(x):
    return tuple(x.shape), str(x.dtype), bool(getattr(x, "weak_type", False))


def _key(name, args, static) -> str:
    """The entry's file key (see the module docstring)."""
    import jax
    import jaxlib

    leaves, tree = jax.tree_util.tree_flatten(args)
    avals = [_aval(x) for x in leaves]
    parts = (name, str(tree), avals, sorted((k, repr(v)) for k, v in static.items()), jax.__version__,
             jaxlib.__version__, _package_source(), bool(jax.config.jax_enable_x64), jax.default_backend(),
             str(jax.config.jax_default_matmul_precision))
    return hashlib.sha256(repr(parts).encode()).hexdigest()


def _package_source() -> str:
    """jaxdelay's version and a hash of its Python source (any edit gives new keys)."""
    global _source
    if _source is None:
        h = hashlib.sha256()
        root = Path(__file__).resolve().parent
        for p in sorted(root.rglob("*.py")):
            h.update(str(p.relative_to(root)).encode())
            h.update(p.read_bytes())
        try:
            from importlib.metadata import version
            v = version("jaxdelay")
        except Exception:  # noqa: BLE001 - not installed (a source checkout)
            v = "source"
        _source = f"{v}:{h.hexdigest()}"
    return _source


def _source_tag() -> str:
    return hashlib.sha256(_package_source().encode()).hexdigest()[:12]


def _path(name, key) -> Path:
    """``NAME-SOURCE-KEY.jaxexport``: SOURCE tags the package source the entry was exported from."""
    return _dir / f"{name}-{_source_tag()}-{key[:32]}{SUFFIX}"


def _evict_stale(path: Path, name: str) -> None:
    """Remove ``name``'s entries exported from another package source (an edit or upgrade made them
    unreachable: their keys can no longer be formed), so the folder does not grow with every edit."""
    keep = f"{name}-{_source_tag()}-"
    for old in path.parent.glob(f"{name}-*{SUFFIX}"):
        if not old.name.startswith(keep) and old.name[len(name) + 1:].count("-") <= 1:  # this name's, not a longer one's
            try:
                old.unlink()
            except OSError:
                pass


def _register() -> None:
    """Output types that are named tuples, for the serialized tree structures (once)."""
    global _registered
    if _registered:
        return
    import jax
    from ._system import ClosedLoop, DelayedOutputLoop, LoopDelayVertex, Vertex

    for t in (ClosedLoop, DelayedOutputLoop, Vertex, LoopDelayVertex):
        try:
            jax.export.register_namedtuple_serialization(t, serialized_name=f"jaxdelay.{t.__name__}")
        except ValueError:  # already registered
            pass
    _registered = True


def _load_or_export(jitted, name, key, args, static):
    """The jitted call of the exported function: from its file, else exported now (and written)."""
    import jax

    try:
        _register()
    except Exception:  # noqa: BLE001
        return None

    path = _path(name, key)
    try:
        exp = _read(path, key)
        if exp is not None:
            stats["hits"] += 1
            return jax.jit(exp.call)
    except Exception:  # noqa: BLE001 - a corrupt or foreign file: export again and replace it
        pass
    try:
        sds = jax.tree_util.tree_map(lambda x: jax.ShapeDtypeStruct(x.shape, x.dtype,
                                                                    weak_type=bool(getattr(x, "weak_type", False))), args)
        exp = jax.export.export(jitted)(*sds, **static)
        payload = exp.serialize()
        stats["exports"] += 1
    except Exception:  # noqa: BLE001 - not exportable (or no flatbuffers): plain jit
        stats["fallbacks"] += 1
        return None
    try:
        _write(path, key, payload)
        _evict_stale(path, name)
    except Exception:  # noqa: BLE001 - a read-only or full disk: still use it in this process
        pass
    return jax.jit(exp.call)


def _read(path: Path, key: str):
    import jax

    try:
        data = path.read_bytes()
    except FileNotFoundError:
        return None
    head = FORMAT + key.encode() + b"\n"
    if not data.startswith(head):
        raise ValueError("not this entry")
    digest, payload = data[len(head):len(head) + 64], data[len(head) + 65:]
    if hashlib.sha256(payload).hexdigest().encode() != digest:
        raise ValueError("checksum")
    return jax.export.deserialize(bytearray(payload))


def _write(path: Path, key: str, payload) -> None:
    payload = bytes(payload)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{threading.get_ident()}.tmp")
    with open(tmp, "wb") as f:
        f.write(FORMAT + key.encode() + b"\n" + hashlib.sha256(payload).hexdigest().encode() + b"\n" + payload)
    os.replace(tmp, path)   # atomic: a concurrent reader sees the old file or the whole new one


# resident memory (MiB) just after the last trim and the last full release by memory (release_if_crowded)
_trimmed_mib = _released_mib = 0.0
TRIM_STEP_MIB = 128   # a process above its bound trims again only after growing this much since its last trim


def trim_staging() -> bool:
    """Empty JAX's staging caches (traced jaxprs, lowered modules) and trim the C heap, keeping every executable
    that a live ``jax.jit`` function holds: those calls stay as fast as before, and nothing is compiled again
    for them. The staging caches hold about 70 % of what a compiled function adds to the resident memory
    (measured with jaxlib 0.10.2: 30 shapes of one jitted function, 185 MiB, of which this gives back 139 MiB).

    Returns
    -------
    bool
        False where this JAX has no ``jax._src.util.clear_all_caches`` (nothing was emptied then).
    """
    import gc

    from ._xla import trim_heap

    try:
        from jax._src import util
        clear_all = util.clear_all_caches
    except (ImportError, AttributeError):
        return False
    clear_all()
    gc.collect()
    trim_heap()
    return True


def release_if_crowded(fraction: float = 0.5, resident_mib: float | None = None) -> bool:
    """Drop JAX's compiled executables when the process holds many memory mappings, or much memory.

    Each loaded XLA CPU executable holds ~50 mappings, and a process that reaches ``vm.max_map_count``
    dies of a segmentation fault in the next load (``jaxdelay._xla``). For programs (the CLI, the
    tests): it empties the caches of the whole process (``jax.clear_caches()`` and this module's
    in-memory calls); later calls load the executables again from the persistent cache.

    With ``resident_mib``, a process above that resident memory, and grown by :data:`TRIM_STEP_MIB` since
    its last trim, empties the staging caches (:func:`trim_staging`: no executable is lost, but what was
    traced is traced again, so not on every call); if it is still above, and has grown by a quarter since
    the last full release (so that a process whose own data is that large does not release on every call),
    it drops the executables too.

    Parameters
    ----------
    fraction : float
        Act when the mappings exceed this fraction of ``vm.max_map_count``.
    resident_mib : float, optional
        Act when the resident memory exceeds this many MiB (``VmRSS``).

    Returns
    -------
    bool
        Whether any cache was emptied (False where ``/proc`` cannot be read).
    """
    global _trimmed_mib, _released_mib
    from ._xla import map_count, map_limit, resident_mib as current, trim_heap

    n, limit = map_count(), map_limit()
    crowded = n is not None and limit is not None and n >= fraction * limit
    if not crowded:
        rss = current() if resident_mib is not None else None
        if rss is None or rss <= resident_mib or rss <= _trimmed_mib + TRIM_STEP_MIB:
            return False
        trim_staging()
        rss = _trimmed_mib = current() or 0.0
        if rss <= resident_mib or rss <= 1.25 * _released_mib:
            return True
    import gc

    import jax

    clear()
    jax.clear_caches()
    gc.collect()
    trim_heap()
    if resident_mib is not None:
        _released_mib = _trimmed_mib = current() or 0.0
    return True
