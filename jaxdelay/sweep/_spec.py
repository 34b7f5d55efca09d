"""Sweep specs (contract: ``sweeps/*.toml``): parsing, validation, and the canonical form that
identifies a sweep in its output folder.

Every error names the spec file and the field, and says how to fix it.
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import tomllib
from pathlib import Path
from typing import Any

import numpy as np

from .._matrix import as_matrix
from .._system import System, load_system, augment, gain_shape_error
from ..errors import InputError
from ..types import ControllerKind

TOP_KEYS = ("name", "description", "system", "controller", "nc", "condition", "gain", "grid", "design", "screen", "solvers",
            "d_min")
SOLVERS = ("CLARABEL", "SCS", "MOSEK")
GRID_KEYS = ("h_max", "gamma", "d")
CONDITIONS = {"corollary1": False, "theorem1": True, "corollary2": False, "theorem2": True}
SCREEN_KEYS = ("n_delays", "n_samples")


@dataclasses.dataclass(frozen=True)
class SweepSpec:
    """A validated sweep spec (``sweeps/*.toml``; every key in docs/formats.md).

    Build one with :func:`load_spec` or :func:`spec_from_dict`, which check every field.

    Attributes
    ----------
    source, name, description : str
        The spec file, the sweep's name (the file's stem by default) and free text.
    system_ref : str
        The ``system`` entry as written (a file or ``paper:N``); ``system`` the loaded :class:`jaxdelay.System`.
    controller : ControllerKind
        SOF or DOF (equal to the strings ``"sof"`` / ``"dof"``); ``nc`` the DOF order.
    rate_bound : bool
        Theorem 1/2 (a d axis) rather than Corollary 1/2 (any delay rate).
    gain : array, dict or None
        None for a synthesis sweep, else the controller analysed: an F array (SOF) or a DOF dict.
    h_max, gamma, d : tuple of float
        The grid axes; ``d`` is ``(None,)`` for Corollary 1/2 sweeps.
    design, screen : dict
        Options of the designs and of the JAX screen.
    solvers : tuple of str or None
        The SDP solver chain of fixed-gain analyses (None: the library's default).
    condition_name : str or None
        A registry condition beyond the paper's (``wirtinger``, ``bessel-legendre-N``); None: the paper's.
    d_min : float, str or None
        The lower delay-rate bound of the two-sided form: a number, or ``"-d"`` (−d at each grid d).
    """

    source: str
    name: str
    description: str
    system_ref: str
    system: System
    controller: ControllerKind  # SOF | DOF (equal to the strings "sof" / "dof")
    nc: int | None
    rate_bound: bool           # Theorem 1/2 (d axis) vs Corollary 1/2
    gain: Any
    h_max: tuple[float, ...]
    gamma: tuple[float, ...]
    d: tuple[float | None, ...]
    design: dict
    screen: dict
    solvers: tuple[str, ...] | None = None   # SDP solver chain of fixed-gain analyses (None: the library's default)
    condition_name: str | None = None  # a registry condition beyond the paper's (wirtinger, bessel-legendre-N); None: the paper's
    d_min: float | str | None = None  # lower delay-rate bound of the two-sided form: a number, or "-d" (−d at each grid d)

    def d_min_at(self, d) -> float | None:
        """The lower rate bound at grid value ``d`` (None: one-sided).

        Parameters
        ----------
        d : float
            A value of the d axis.

        Returns
        -------
        float or None
        """
        if self.d_min is None:
            return None
        return -float(d) if self.d_min == "-d" else float(self.d_min)

    def condition_at(self, d):
        """The condition of the grid points at ``d``: the registry name, or its two-sided Condition.

        Parameters
        ----------
        d : float or None
            A value of the d axis.

        Returns
        -------
        str, Condition or None
            None: the paper's condition.
        """
        if self.d_min is None:
            return self.condition_name
        from ..lmi.conditions import get_condition

        return get_condition(self.condition_name, dof=self.controller == "dof", d=d, d_min=self.d_min_at(d))

    def design_at(self, d) -> dict:
        """The design options of the grid points at ``d`` (``d_min`` added for the two-sided form).

        Parameters
        ----------
        d : float or None
            A value of the d axis.

        Returns
        -------
        dict
        """
        return self.design if self.d_min is None else {**self.design, "d_min": self.d_min_at(d)}

    @property
    def fixed_gain(self) -> bool:
        """True when the spec analyses one given controller (a ``gain`` key) rather than designing."""
        return self.gain is not None

    @property
    def condition(self) -> str:
        """The condition's name: the registry name given, else the paper's (theorem1/2, corollary1/2)."""
        if self.condition_name is not None:
            return self.condition_name
        return ("theorem" if self.rate_bound else "corollary") + ("2" if self.controller == "dof" else "1")

    @property
    def shape(self) -> tuple[int, int, int]:
        """Grid shape (len d, len h_max, len gamma)."""
        return len(self.d), len(self.h_max), len(self.gamma)

    @property
    def n_points(self) -> int:
        """The number of grid points, len(d) · len(h_max) · len(γ)."""
        a, b, c = self.shape
        return a * b * c

    @property
    def kind(self) -> str:
        """``"fixed gain"`` or ``"synthesis"``."""
        return "fixed gain" if self.fixed_gain else "synthesis"

    def canonical(self) -> dict:
        """Everything that determines the results (not the file's name or comments).

        Returns
        -------
        dict
            JSON-ready; its hash is :meth:`digest`.
        """
        def mat(M):
            return np.asarray(M, float).tolist()
        gain = None
        if self.gain is not None:
            gain = ({k: (mat(v) if isinstance(v, np.ndarray) else v) for k, v in self.gain.items()}
                    if isinstance(self.gain, dict) else mat(self.gain))
        return {
            "system": {k: mat(getattr(self.system, k)) for k in self.system.names()},
            "controller": self.controller, "nc": self.nc, "condition": self.condition, "gain": gain,
            "grid": {"h_max": list(self.h_max), "gamma": list(self.gamma), "d": list(self.d)},
            "design": self.design, "screen": self.screen, **({"solvers": list(self.solvers)} if self.solvers else {}),
            **({"d_min": self.d_min} if self.d_min is not None else {}),  # absent: digests of one-sided specs unchanged
        }

    def digest(self) -> str:
        """SHA-256 of :meth:`canonical`: a results folder refuses a spec with another digest.

        Returns
        -------
        str
        """
        return hashlib.sha256(json.dumps(self.canonical(), sort_keys=True).encode()).hexdigest()

    def to_json(self) -> dict:
        """:meth:`canonical` with the spec's names and source, as stored in the results database.

        Returns
        -------
        dict
        """
        out = self.canonical()
        out.update(source=self.source, name=self.name, description=self.description, system_ref=self.system_ref,
                   system_name=self.system.name, kind=self.kind)
        return out


def _round(x: float) -> float:
    return float(f"{x:.12g}")


def _axis_count(value) -> int:
    """How many points an axis will have, computed without building it (1 where the form is bad:
    :func:`_axis` then says what is wrong)."""
    try:
        if isinstance(value, list):
            return len(value)
        if isinstance(value, dict) and "num" in value and isinstance(value["num"], int):
            return max(1, int(value["num"]))
        if isinstance(value, dict) and "step" in value:
            span = (float(value["stop"]) - float(value["start"])) / float(value["step"])
            return max(1, int(math.floor(span + 1e-9)) + 1) if math.isfinite(span) else 1
    except (KeyError, TypeError, ValueError, OverflowError, ZeroDivisionError):
        pass
    return 1


_HOW = ("give a list like [0.1, 0.2] or a range like {start = 0.1, stop = 1.0, num = 10} "
        "(or step = 0.1 instead of num)")


def _axis(value, source: str, field: str, *, positive: bool) -> tuple[float, ...]:
    """A grid axis from a range table, a list or one number: distinct, finite values (> 0 when
    ``positive``, else ≥ 0), rounded to 12 digits and sorted."""
    if isinstance(value, dict):
        vals = _range(value, source, field)
    elif isinstance(value, list):
        if not value:
            raise InputError(f"is empty; {_HOW}", source, field)
        for v in value:
            if not _is_num(v):
                raise InputError(f"entries must be numbers, got {v!r}", source, field)
        vals = [float(v) for v in value]
    elif _is_num(value):
        vals = [float(value)]
    else:
        raise InputError(f"must be a list of numbers or a range, got {value!r}; {_HOW}", source, field)
    vals = [_round(v) for v in vals]
    for v in vals:
        if not math.isfinite(v) or (positive and v <= 0) or (not positive and v < 0):
            raise InputError(f"values must be finite and {'> 0' if positive else '>= 0'}, got {v}", source, field)
    if len(set(vals)) != len(vals):
        raise InputError("values must be distinct", source, field)
    return tuple(sorted(vals))


def _range(value: dict, source: str, field: str) -> list[float]:
    """The values of a range table ``{start, stop, num}`` (linspace) or ``{start, stop, step}``."""
    unknown = set(value) - {"start", "stop", "num", "step"}
    if unknown:
        raise InputError(f"unknown key {sorted(unknown)[0]!r} in the range; {_HOW}", source, field)
    for k in ("start", "stop"):
        if k not in value:
            raise InputError(f"a range needs {k}; {_HOW}", source, field)
        if not _is_num(value[k]):
            raise InputError(f"{k} must be a number, got {value[k]!r}", source, f"{field}.{k}")
    start, stop = float(value["start"]), float(value["stop"])
    if ("num" in value) == ("step" in value):
        raise InputError(f"a range needs exactly one of num and step; {_HOW}", source, field)
    if "num" in value:
        num = value["num"]
        if isinstance(num, bool) or not isinstance(num, int) or num < 1:
            raise InputError(f"num must be an integer >= 1, got {num!r}", source, f"{field}.num")
        vals = np.linspace(start, stop, num)
    else:
        step = value["step"]
        if not _is_num(step) or float(step) <= 0:
            raise InputError(f"step must be a number > 0, got {step!r}", source, f"{field}.step")
        if stop < start:
            raise InputError(f"stop ({stop}) is below start ({start})", source, field)
        num = int(math.floor((stop - start) / float(step) + 1e-9)) + 1
        vals = start + float(step) * np.arange(num)
    return [float(v) for v in vals]


def _is_num(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(float(v))


def _gain(value, spec_path: Path, source: str, system: System, controller: ControllerKind, nc: int | None):
    """An F array (SOF) or a DOF dict, from a matrix literal, a table, or a certificate file."""
    if isinstance(value, str):
        value = _gain_of_certificate(value, spec_path, source, controller)
    if controller == "sof":
        F = as_matrix(value, source, "gain")
        err = gain_shape_error(F, system.m, system.p, "gain")
        if err:
            raise InputError(err, source, "gain")
        return F
    if not isinstance(value, dict):
        raise InputError("for controller = \"dof\" the gain is a table {Ac = .., Bc = .., Cc = .., Dc = ..} "
                         "or a certificate file", source, "gain")
    return _dof_gain(value, source, system, nc)


def _gain_of_certificate(path: str, spec_path: Path, source: str, controller: ControllerKind):
    """The controller of a certificate file (relative to the spec): F for SOF, the DOF dict otherwise."""
    from ..certificate import load_certificate

    p = Path(path)
    if not p.is_absolute():
        p = spec_path.parent / p
    try:
        cert = load_certificate(str(p))
    except InputError as e:  # name the spec and its field too, not only the certificate file
        raise InputError(f"{e}", source, "gain") from None
    value = {k: (np.asarray(v).tolist() if isinstance(v, np.ndarray) else v) for k, v in cert.controller.items()}
    kind = value.get("kind")
    if kind != controller:
        raise InputError(f"the certificate {str(p)!r} holds a {kind} controller but controller = {controller.value!r}", source, "gain")
    return value["F"] if kind == "sof" else value


def _dof_gain(value: dict, source: str, system: System, nc: int | None) -> dict:
    """The DOF gain table {Ac, Bc, Cc, Dc}, checked against the plant and ``nc``."""
    from .._system import dof_to_Fbar

    parts = {}
    for k in ("Ac", "Bc", "Cc", "Dc"):
        if k not in value:
            raise InputError(f"the DOF gain needs {k}", source, f"gain.{k}")
        parts[k] = as_matrix(value[k], source, f"gain.{k}")
    k_nc = parts["Ac"].shape[0]
    if nc is not None and k_nc != nc:
        raise InputError(f"Ac is {k_nc}×{parts['Ac'].shape[1]} but nc = {nc}", source, "gain.Ac")
    try:
        Fbar = dof_to_Fbar(parts["Ac"], parts["Bc"], parts["Cc"], parts["Dc"])
    except ValueError:
        raise InputError("Ac, Bc, Cc, Dc have incompatible shapes (Ac nc×nc, Bc nc×p, Cc m×nc, Dc m×p)", source, "gain") from None
    plant = augment(system, k_nc)
    err = gain_shape_error(Fbar, plant.m, plant.p, "[[Dc, Cc], [Bc, Ac]]")
    if err:
        raise InputError(err, source, "gain")
    return {"kind": "dof", "nc": int(k_nc), **parts}


def load_spec(path: str | Path) -> SweepSpec:
    """Read and validate a sweep spec (TOML).

    Parameters
    ----------
    path : str or Path
        The spec file; files named in it are relative to its folder.

    Returns
    -------
    SweepSpec

    Raises
    ------
    InputError
        When the file is missing, not TOML, or a field is wrong; the message names the file and field
        (``error: FILE: field 'grid.gamma': ...``).

    Examples
    --------
    >>> from jaxdelay.sweep import load_spec
    >>> spec = load_spec("sweeps/example2_sof.toml")     # doctest: +SKIP
    >>> spec.n_points                                      # doctest: +SKIP
    160
    """
    path = Path(path)
    source = str(path)
    if not path.exists():
        raise InputError("sweep spec not found", source)
    if path.is_dir():
        raise InputError("is a folder; give a sweep spec (.toml)", source)
    from .._limits import check_regular_file

    check_regular_file(path, source, "sweep spec")
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as e:
        raise InputError(f"not valid TOML ({e})", source) from None
    except (OSError, UnicodeDecodeError) as e:
        raise InputError(f"cannot read the spec ({e.__class__.__name__})", source) from None
    return spec_from_dict(data, source, base=path.parent)


def spec_from_dict(data: dict, source: str = "<spec>", base: Path | None = None) -> SweepSpec:
    """A checked :class:`SweepSpec` from a parsed TOML table.

    Sections are checked in file order.

    Parameters
    ----------
    data : dict
        The spec's keys (docs/formats.md).
    source : str
        The name used in error messages.
    base : Path, optional
        The folder files named in ``data`` are relative to (default: the current folder).

    Returns
    -------
    SweepSpec

    Raises
    ------
    InputError
        On an unknown key or a wrong field, naming ``source`` and the field.
    """
    base = Path(".") if base is None else Path(base)
    unknown = set(data) - set(TOP_KEYS)
    if unknown:
        raise InputError(f"unknown key; expected one of {', '.join(TOP_KEYS)}", source, sorted(unknown)[0])
    name, description = data.get("name", Path(source).stem), data.get("description", "")
    for k, v in (("name", name), ("description", description)):
        if not isinstance(v, str):
            raise InputError("must be a string", source, k)
    sysref, system = _spec_system(data.get("system"), base, source)
    controller, nc = _spec_controller(data, source)
    condition = data.get("condition", "corollary1")
    condition_name, rate = _spec_condition(condition, data.get("grid"), controller, source)
    gain = None
    if "gain" in data:
        gain = _gain(data["gain"], base / "spec.toml", source, system, controller, nc)
        if isinstance(gain, dict):
            nc = gain["nc"]
    h_max, gamma, d = _spec_grid(data.get("grid"), rate, condition, source)
    design = _spec_design(data.get("design", {}), gain, source)
    if "structure" in design:
        _spec_structure(design["structure"], system, controller, nc, source)
    screen = _spec_screen(data.get("screen", {}), source)
    solvers = _spec_solvers(data.get("solvers"), gain, source)
    if condition_name is not None and gain is None:
        design = {**design, "condition": condition_name}
    d_min = _spec_d_min(data.get("d_min"), condition_name or condition, d, controller, source)
    return SweepSpec(source, name, description, sysref, system, controller, None if nc is None else int(nc), rate, gain,
                     h_max, gamma, d, dict(design), dict(screen), solvers, condition_name, d_min)


def _spec_d_min(d_min, condition, d_axis, controller, source):
    """``d_min``: None, a number, or "-d"; checked at every d of the grid (InputError naming d_min)."""
    if d_min is None:
        return None
    if d_min != "-d" and (isinstance(d_min, bool) or not isinstance(d_min, (int, float))):
        raise InputError(f"must be a number or \"-d\" (−d at each grid point), got {d_min!r}", source, "d_min")
    from ..lmi.conditions import get_condition

    for d in d_axis:
        get_condition(condition, dof=controller == "dof", d=d, d_min=-d if (d_min == "-d" and d is not None) else
                      (d_min if d_min != "-d" else 0.0), source=source, d_min_field="d_min")
    return d_min if d_min == "-d" else float(d_min)


def _spec_system(sysref, base: Path, source: str) -> tuple[str, System]:
    """(the spec's ``system`` string, the plant it names: a file relative to ``base`` or paper:N)."""
    if sysref is None:
        raise InputError("is required: a system file (relative to the spec) or paper:1, paper:2, paper:3", source, "system")
    if not isinstance(sysref, str):
        raise InputError("must be a string: a system file or paper:1, paper:2, paper:3", source, "system")
    if sysref.startswith(("paper:", "example:", "own:")):  # the built-ins (jaxdelay.load_system)
        sys_path = sysref
    else:
        p = Path(sysref)
        sys_path = str(p if p.is_absolute() else base / p)
    try:
        return sysref, load_system(sys_path)
    except InputError as e:
        raise InputError(f"{e}", source, "system") from None


def _spec_controller(data: dict, source: str) -> tuple[ControllerKind, int | None]:
    """(controller kind, nc as given) of the spec."""
    controller = ControllerKind.parse(data.get("controller", "sof"), "controller", source)
    nc = data.get("nc")
    if controller == "dof":
        if "gain" not in data and nc is None:
            raise InputError("controller = \"dof\" needs nc = <controller order> (the paper uses 2 for Examples 1, 2 and 4 for Example 3)", source, "nc")
        if nc is not None and (isinstance(nc, bool) or not isinstance(nc, int) or nc < 1):
            raise InputError(f"must be an integer >= 1, got {nc!r}", source, "nc")
    elif nc is not None:
        raise InputError("nc is only used with controller = \"dof\"", source, "nc")
    return controller, nc


def _spec_condition(condition, grid, controller: str, source: str) -> tuple[str | None, bool]:
    """(registry condition name or None for the paper's, rate_bound)."""
    condition_name, rate = _registry_condition(condition, grid, controller, source)
    if condition_name is None:
        if not isinstance(condition, str) or condition not in CONDITIONS:
            raise InputError(f"must be \"corollary1\" or \"theorem1\" (or theorem2/corollary2 for DOF), got {condition!r}", source, "condition")
        if condition.endswith("2") and controller != "dof":
            raise InputError(f"{condition} is the DOF condition; use controller = \"dof\" or condition = \"{condition[:-1]}1\"", source, "condition")
        rate = CONDITIONS[condition]
    return condition_name, rate


def _spec_grid(grid, rate: bool, condition, source: str):
    """(h_max, gamma, d) axes of ``[grid]``; d is (None,) for an any-rate condition."""
    if not isinstance(grid, dict):
        raise InputError("a [grid] table is required, with h_max and gamma (and d for theorem1)", source, "grid")
    unknown = set(grid) - set(GRID_KEYS)
    if unknown:
        raise InputError(f"unknown axis; expected {', '.join(GRID_KEYS)}", source, f"grid.{sorted(unknown)[0]}")
    for k in ("h_max", "gamma"):
        if k not in grid:
            raise InputError("is required", source, f"grid.{k}")
    from .._limits import check_gamma, check_grid, check_h_max

    # sizes first: a grid is refused before any axis is allocated
    check_grid({f"grid.{k}": _axis_count(grid[k]) for k in GRID_KEYS if k in grid and (k != "d" or rate)}, source)
    h_max = _axis(grid["h_max"], source, "grid.h_max", positive=True)
    gamma = _axis(grid["gamma"], source, "grid.gamma", positive=True)
    for v in (h_max[0], h_max[-1]):
        check_h_max(v, source, "grid.h_max")
    for v in (gamma[0], gamma[-1]):
        check_gamma(v, source, "grid.gamma")
    if rate:
        if "d" not in grid:
            raise InputError(f"{condition} bounds the delay rate: give grid.d (values >= 0)", source, "grid.d")
        return h_max, gamma, _axis(grid["d"], source, "grid.d", positive=False)
    if "d" in grid:
        raise InputError(f"{condition} covers any delay rate and has no d axis; use condition = \"theorem1\" for a d axis",
                         source, "grid.d")
    return h_max, gamma, (None,)


def _spec_design(design, gain, source: str) -> dict:
    """The ``[design]`` options (synthesis sweeps only; the sweep sets the grid's own keys)."""
    if not isinstance(design, dict):
        raise InputError("must be a table of options passed to jaxdelay.synthesis.design", source, "design")
    for k in ("controller", "nc", "h_max", "d", "gamma", "warm_start"):
        if k in design:
            raise InputError(f"{k} is set by the sweep, not in [design]", source, f"design.{k}")
    if gain is not None and design:
        raise InputError("[design] options apply to synthesis sweeps only (this spec has a fixed gain)", source, "design")
    return design


def _spec_structure(structure, system: System, controller: ControllerKind, nc, source: str) -> None:
    """Check ``[design] structure`` (a structure object, docs/formats.md) against the plant and the spec's
    controller kind and order (the structure must name the same ones)."""
    from ..structures import structure_from_dict

    field = "design.structure"
    try:
        st = structure_from_dict(structure, source).bind(system)
    except InputError as e:
        raise InputError(e.message, source, field) from None
    if st.kind.value != controller or (st.kind.is_dof and st.nc != nc):
        want = f"controller = \"{st.kind.value}\"" + (f", nc = {st.nc}" if st.kind.is_dof else "")
        raise InputError(f"the structure {st!r} needs {want} in the spec", source, field)


def _spec_screen(screen, source: str) -> dict:
    """The ``[screen]`` options: integers (n_delays ≥ 2, the others ≥ 0)."""
    if not isinstance(screen, dict):
        raise InputError("must be a table", source, "screen")
    for k, v in screen.items():
        if k not in SCREEN_KEYS:
            raise InputError(f"unknown screening option; expected {', '.join(SCREEN_KEYS)}", source, f"screen.{k}")
        if isinstance(v, bool) or not isinstance(v, int) or v < (2 if k == "n_delays" else 0):
            raise InputError(f"must be an integer >= {2 if k == 'n_delays' else 0}, got {v!r}", source, f"screen.{k}")
    return screen


def _spec_solvers(solvers, gain, source: str) -> tuple[str, ...] | None:
    """The fixed-gain sweep's solver chain (upper-case names), or None."""
    if solvers is None:
        return None
    if (not isinstance(solvers, list) or not solvers
            or not all(isinstance(x, str) and x.upper() in SOLVERS for x in solvers)):
        raise InputError(f"must be a non-empty list of solver names from {', '.join(SOLVERS)}, tried in order", source, "solvers")
    if gain is None:
        raise InputError("solvers applies to fixed-gain sweeps; for synthesis put solver options in [design]", source, "solvers")
    return tuple(x.upper() for x in solvers)


def _registry_condition(condition, grid, controller, source):
    """(name, rate_bound) for a registry condition other than the paper's (rate-bounded exactly when
    the spec has a d axis), or (None, None) for the paper's names (checked by the caller)."""
    if not isinstance(condition, str) or condition in CONDITIONS:
        return None, None
    from ..lmi.conditions import get_condition

    rate = isinstance(grid, dict) and "d" in grid
    cond = get_condition(condition, dof=controller == "dof", d=0.0 if rate else None, source=source, field="condition")
    return cond.name, rate
