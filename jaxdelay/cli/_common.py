"""Shared pieces of the CLI: error guard, JSON output, matrix-literal parsing, option types."""
from __future__ import annotations

import enum
import json
import math
import os
import sys
from pathlib import Path

import click
import numpy as np

from ..errors import InputError, SolverFailure


def enable_compile_cache() -> None:
    """Keep JAX's compiled code on disk (``~/.cache/jaxdelay/xla/<machine>``) unless a cache is already set.

    Compiling the batched screens costs ~30 s per plant shape. Every compilation is cached (minimum
    compile time 0: with JAX's default of 1 s, most of a design's small compilations were redone in
    each run; also in a folder the user set with ``JAX_COMPILATION_CACHE_DIR``, unless
    ``JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS`` is set too), as whole files with a checksum, one folder per machine kind (:mod:`jaxdelay._xla_cache`:
    sweeps share the cache with their worker processes, and interrupted processes must not leave a
    damaged entry behind), and so is the traced and lowered form of the batched functions
    (:func:`enable_export_cache`). ``JAXDELAY_XLA_CACHE=DIR`` puts the compilation cache elsewhere
    (``0``: none). This is a CLI (and test) choice: the library itself leaves JAX's global
    configuration alone.
    """
    import jax

    from .. import _xla_cache

    try:
        if not jax.config.jax_compilation_cache_dir:
            env = os.environ.get("JAXDELAY_XLA_CACHE")
            if env is not None and _xla_cache.switched_off(env):
                return
            base = env or os.path.join(os.path.expanduser("~"), ".cache", "jaxdelay", "xla")
            _xla_cache.install(_xla_cache.machine_dir(base), 0.0)
        elif "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS" not in os.environ:
            # the user's own folder (JAX_COMPILATION_CACHE_DIR): theirs to choose, but with JAX's default of 1 s
            # most of a design's small programs were compiled again in every run
            jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
    except Exception:  # noqa: BLE001 - a cache is an optimisation only
        pass
    enable_export_cache()


def enable_export_cache() -> None:
    """Beside the compilation cache, the traced and lowered batched functions (``jaxdelay._aot``:
    a compilation-cache hit still traces and lowers in every process; ~2 s of a sweep's start).
    Off with the compilation cache (``jax_enable_compilation_cache`` false, or no folder) or with
    ``JAXDELAY_EXPORT_CACHE=0``; ``JAXDELAY_EXPORT_CACHE=DIR`` puts it elsewhere."""
    try:
        import jax

        from .. import _aot

        on = jax.config.jax_enable_compilation_cache
        d = _aot.default_dir(jax.config.jax_compilation_cache_dir if on else None)
        if d is not None and (on or "JAXDELAY_EXPORT_CACHE" in os.environ):
            _aot.enable(d)
    except Exception:  # noqa: BLE001 - an optimisation only
        pass


def run_guarded(fn, debug: bool = False, program: bool = False) -> int:
    """Run a click main; map errors to the contract's exit codes and one-line messages.

    ``program``: this is the process's own command line (not an in-process call): it ends with
    ``os._exit`` after the exit handlers ran, so that a SIGINT arriving while the command winds
    down (a sweep's last export, interpreter finalization, which restores the default handler and
    died by the signal) still gives the one-line message and exit 130."""
    from .. import _interrupt

    try:
        code = _run_mapped(fn, debug)
        if program:
            _interrupt.quiet()  # from here on a SIGINT only sets the flag
    except KeyboardInterrupt:  # landed between the command's end and the line above
        if program:
            _interrupt.quiet()
        click.echo("error: interrupted", err=True)
        code = 130
    if program:
        import atexit

        atexit._run_exitfuncs()  # what interpreter shutdown would run, before the last look at the flag
    if _interrupt.pending() and code != 130:  # the KeyboardInterrupt was swallowed (e.g. inside an XLA callback)
        click.echo("error: interrupted", err=True)
        code = 130
    if program:
        # Leave without interpreter finalization: with native solver/XLA threads cut off mid-work
        # (an interrupt) it crashed (SIGSEGV, exit −11) after the message was printed.
        for f in (sys.stdout, sys.stderr):
            try:
                f.flush()
            except (OSError, ValueError):
                pass
        os._exit(code)
    sys.exit(code)


def _run_mapped(fn, debug: bool) -> int:
    """``fn()``'s exit code, with errors mapped to the contract's codes and one-line messages."""
    try:
        rv = fn()
        code = rv if isinstance(rv, int) else 0
    except InputError as e:
        if debug:
            raise
        click.echo(f"error: {as_flags(e)}", err=True)
        code = 2
    except click.exceptions.Exit as e:
        code = e.exit_code
    except click.exceptions.Abort:  # click's form of a KeyboardInterrupt (or EOF at a prompt)
        click.echo("error: interrupted", err=True)
        code = 130
    except click.ClickException as e:
        if debug:
            raise
        msg = e.format_message()
        if isinstance(e, click.UsageError) and e.ctx is not None:
            msg = f"{msg} (see '{e.ctx.command_path} --help')"
        click.echo(f"error: {msg}", err=True)
        code = 2 if isinstance(e, click.UsageError) else e.exit_code
    except SolverFailure as e:
        if debug:
            raise
        click.echo(f"error: solver failure: {e}", err=True)
        code = 1
    except KeyboardInterrupt:
        click.echo("error: interrupted", err=True)
        code = 130
    except Exception as e:  # an internal bug: still one line, unless --debug
        if debug:
            raise
        click.echo(f"error: internal error ({e.__class__.__name__}: {e}); rerun with --debug for a traceback", err=True)
        code = 3
    return code


# the library names its own arguments (``out``, ``workers``); the CLI says which flag gave them
LIBRARY_ARGUMENT_FLAGS = {"out": "--out", "workers": "--workers", "scheduler": "--scheduler"}


def as_flags(e: InputError) -> InputError:
    """``e`` with a library argument's name replaced by the command-line flag that set it."""
    flag = LIBRARY_ARGUMENT_FLAGS.get(e.field)
    return e if flag is None else InputError(e.message, e.source, flag)


def emit_json(obj) -> None:
    """Print one JSON object on stdout (NaN/Inf written as null, numpy types converted)."""
    click.echo(json.dumps(to_jsonable(obj)))


def to_jsonable(obj):
    if hasattr(obj, "to_dict") and callable(obj.to_dict):  # Controller, Certificate, results
        return to_jsonable(obj.to_dict())
    if isinstance(obj, enum.Enum):
        return to_jsonable(obj.value)
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, (np.floating, float)):
        f = float(obj)
        return f if math.isfinite(f) else None
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, np.bool_):
        return bool(obj)
    return obj


def parse_matrix(text: str, field: str = "--gain") -> np.ndarray:
    """A matrix literal like '[[-7.1, 0.45]]' (a JSON list of rows); a number or a flat list of
    numbers ('-1', '[-1.0]', '[-7.1, 0.45]') is one row. Read by :func:`jaxdelay._matrix.as_matrix`."""
    from .._limits import check_entries
    from .._matrix import as_matrix

    try:
        val = json.loads(text)
    except (json.JSONDecodeError, RecursionError):
        raise InputError(f"not a matrix literal (write it as a list of rows, like '[[-7.1, 0.45]]'): {text!r}", field=field) from None
    M = as_matrix(val, None, field, what="the matrix")
    check_entries(M, field=field, what="the matrix")
    return M


def write_out(cert, out_p, payload: dict) -> str:
    """Save a verified certificate to ``--out`` (atomically); returns the lines for the terminal.

    Nothing is written when nothing was certified; ``payload["out"]`` records the path otherwise.
    """
    if out_p is None:
        return ""
    if cert is None:
        return "\n  no certificate written (nothing was certified)"
    from ..certificate import save_certificate

    save_certificate(cert, out_p)
    payload["out"] = str(out_p)
    return f"\n  certificate written to {out_p}"


def positive_float(name: str):
    from .._limits import check_gamma, check_h_max

    # the ranges the verifier can decide (jaxdelay._limits), for the options that carry h_max or γ
    limit = {"--hmax": check_h_max, "--gamma": check_gamma}.get(name)

    def cb(ctx, param, value):
        if value is None:
            return None
        if limit is not None:
            return limit(value, field=name)
        if not math.isfinite(value) or value <= 0:
            raise InputError(f"must be a finite number > 0, got {value}", field=name)
        return value
    return cb


def finite_float(name: str):
    def cb(ctx, param, value):
        if value is not None and not math.isfinite(value):
            raise InputError(f"must be a finite number, got {value}", field=name)
        return value
    return cb


def nonneg_float(name: str):
    def cb(ctx, param, value):
        if value is None:
            return None
        if not math.isfinite(value) or value < 0:
            raise InputError(f"must be a finite number >= 0, got {value}", field=name)
        return value
    return cb


def check_writable(path: str | None, field: str = "--out") -> Path | None:
    """Fail early (exit 2) when an output file cannot be written."""
    if path is None:
        return None
    p = Path(path)
    parent = p.parent if str(p.parent) else Path(".")
    if p.is_dir():
        raise InputError("is a folder; give a file name", str(p), field)
    if not parent.exists():
        raise InputError(f"folder {str(parent)!r} does not exist", str(p), field)
    if not parent.is_dir():
        raise InputError(f"{str(parent)!r} is a file, not a folder; give a path inside an existing folder", str(p), field)
    import os
    if not os.access(parent, os.W_OK):
        raise InputError(f"folder {str(parent)!r} is not writable", str(p), field)
    return p


def check_image_path(path: str | None, field: str) -> Path | None:
    """:func:`check_writable`, and a suffix matplotlib can write (checked before any computation:
    savefig refused ``.xyz`` only after the run, and writes ``NAME.png`` for a name without one)."""
    p = check_writable(path, field)
    if p is None:
        return None
    from matplotlib.backend_bases import FigureCanvasBase

    kinds = FigureCanvasBase.get_supported_filetypes()
    ext = p.suffix[1:].lower()
    if ext not in kinds:
        what = f"unsupported image format {p.suffix!r}" if ext else "no image format in the name"
        raise InputError(f"{what}; end the name in .png, .svg or .pdf (matplotlib also writes .eps, .jpg, .tif, .webp, …)",
                         str(p), field)
    return p


def load_benchmarks():
    """The ``benchmarks`` package of a source checkout (the benchmarks are not installed with jaxdelay):
    importable already, or found in the current folder or the checkout this jaxdelay was installed from.

    Returns
    -------
    module

    Raises
    ------
    InputError
        When no ``benchmarks/`` folder can be found.
    """
    import importlib
    import sys
    from pathlib import Path

    try:
        return importlib.import_module("benchmarks")
    except ModuleNotFoundError as e:
        if e.name != "benchmarks":
            raise
    for root in (Path.cwd(), Path(__file__).resolve().parents[2]):
        if (root / "benchmarks" / "__init__.py").is_file():
            sys.path.insert(0, str(root))
            return importlib.import_module("benchmarks")
    raise InputError("the benchmarks are part of the source checkout, not of the installed package: run "
                     "'jaxdelay bench' in a clone of the repository (its benchmarks/ folder)", field="bench")
