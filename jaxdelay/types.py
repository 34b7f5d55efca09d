"""The typed vocabulary of jaxdelay: controllers, Lyapunov–Krasovskii points, solve counts, statuses.

Every layer (LMI problems, verifier, synthesis, sweeps, CLI) speaks these types instead of dicts
and flags. The condition (which LMI family) is :class:`jaxdelay.lmi.conditions.Condition`.

- :class:`ControllerKind`: ``"sof"`` or ``"dof"``, parsed in one place (:meth:`ControllerKind.parse`).
- :class:`Controller`: a static gain F (SOF) or a dynamic controller (A_c, B_c, C_c, D_c) of order
  n_c (DOF), always carried as the static gain F̄ of the plant it acts on (the system itself for
  SOF, its augmentation for DOF; Parlakci 2023, Section 3.2, Theorem 2 / Corollary 2).
- :class:`LKPoint`: the decision variables of one LMI solve: the condition's LK matrices by name
  (P, Q, R, S for the paper's conditions; further names for other families), γ², and the gain.
- :class:`SolveCount`: how many SDPs were set up and how many solver calls they took.
- :class:`Status`: the four statuses of a sweep point / analysis outcome, with their meaning.
"""
from __future__ import annotations

import dataclasses
import enum
import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from .errors import InputError
from ._system import augment


def _as_float_matrix(M, what: str) -> np.ndarray:
    A = np.array(M, dtype=float)
    if A.ndim == 1:
        A = A[None, :]
    if A.ndim != 2:
        raise InputError(f"{what} must be a matrix (2-D), got an array of shape {A.shape}", field=what)
    if not np.all(np.isfinite(A)):
        raise InputError(f"{what} contains NaN or Inf", field=what)
    A.setflags(write=False)
    return A


class _StrEnum(str, enum.Enum):
    """A ``str`` enum that prints, formats and serialises as its value (files keep the plain strings)."""

    def __str__(self) -> str:
        return self.value

    def __format__(self, spec: str) -> str:
        return format(self.value, spec)


class ControllerKind(_StrEnum):
    """Static (``"sof"``) or dynamic (``"dof"``) output feedback. A ``str`` enum: it equals, prints
    and serialises as its value, so files keep the plain strings."""

    SOF = "sof"
    DOF = "dof"

    @classmethod
    def parse(cls, value, field: str = "controller", source: str | None = None) -> "ControllerKind":
        """The kind named by ``value``.

        Parameters
        ----------
        value : ControllerKind or str
            A ControllerKind or the string ``"sof"`` / ``"dof"``.
        field : str
            The field the error names (default ``"controller"``).
        source : str or None
            The file the error names, if any.

        Returns
        -------
        ControllerKind

        Raises
        ------
        InputError
            ``value`` is neither ``"sof"`` nor ``"dof"`` (the error names ``field`` and ``source``).
        """
        try:
            return cls(value)
        except (ValueError, TypeError):
            raise InputError(f"must be \"sof\" (static output feedback) or \"dof\" (dynamic), got {value!r}",
                             source, field) from None

    @property
    def is_dof(self) -> bool:
        """True for a dynamic controller (``"dof"``)."""
        return self is ControllerKind.DOF



@dataclasses.dataclass(frozen=True, eq=False)
class Controller:
    """An output-feedback controller, as the static gain F̄ of the plant it acts on.

    Build it with :meth:`sof` (u = F y) or :meth:`dof` (ẋ_c = A_c x_c + B_c y, u = C_c x_c + D_c y).
    For a DOF controller F̄ = [[D_c, C_c], [B_c, A_c]] of size (m + n_c) × (p + n_c) closes the
    augmented plant (:func:`jaxdelay.augment`); for SOF F̄ = F.

    Attributes
    ----------
    kind : :class:`ControllerKind` (equal to the strings ``"sof"`` / ``"dof"``).
    Fbar : the static gain of the plant the LMI is written for (read-only array).
    m, p : inputs and measured outputs of the (unaugmented) plant.
    """

    kind: ControllerKind
    Fbar: np.ndarray
    m: int
    p: int

    def __post_init__(self):
        object.__setattr__(self, "kind", ControllerKind.parse(self.kind, "controller"))
        F = _as_float_matrix(self.Fbar, "F" if self.kind == "sof" else "F̄")
        object.__setattr__(self, "Fbar", F)
        if F.shape[0] < self.m or F.shape[1] < self.p or F.shape[0] - self.m != F.shape[1] - self.p:
            raise InputError(f"gain of shape {F.shape[0]}×{F.shape[1]} does not fit m={self.m}, p={self.p}",
                             field="controller")
        if self.kind == "sof" and F.shape != (self.m, self.p):
            raise InputError(f"SOF gain must be {self.m}×{self.p}, found {F.shape[0]}×{F.shape[1]}", field="gain")

    # -- construction ---------------------------------------------------------------------------
    @classmethod
    def sof(cls, F) -> "Controller":
        """A static output feedback u = F y.

        Parameters
        ----------
        F : array_like
            The m × p gain (a 1-D array is one row).

        Returns
        -------
        Controller
            Kind ``"sof"``, with F̄ = F.

        Raises
        ------
        InputError
            F is not a matrix or has a NaN or Inf entry (field ``F``).
        """
        F = _as_float_matrix(F, "F")
        return cls("sof", F, F.shape[0], F.shape[1])

    @classmethod
    def dof(cls, Ac, Bc, Cc, Dc) -> "Controller":
        """A dynamic controller ẋ_c = A_c x_c + B_c y, u = C_c x_c + D_c y (Parlakci 2023, Section 3.2).

        Parameters
        ----------
        Ac : array_like or None
            n_c × n_c; None or empty for n_c = 0 (then ``Bc`` and ``Cc`` are not read: the controller is
            the static gain D_c carried as a DOF).
        Bc : array_like
            n_c × p.
        Cc : array_like
            m × n_c.
        Dc : array_like
            m × p; it fixes m and p.

        Returns
        -------
        Controller
            Kind ``"dof"``, with F̄ = [[D_c, C_c], [B_c, A_c]].

        Raises
        ------
        InputError
            ``Dc`` is not a finite matrix (field ``Dc``); a shape of ``Ac``, ``Bc`` or ``Cc`` does not fit
            n_c (the number of rows of ``Ac``) and D_c (that field); an entry of F̄ is NaN or Inf (field ``F̄``).
        """
        Dc = _as_float_matrix(Dc, "Dc")
        m, p = Dc.shape
        Ac_arr = np.asarray([] if Ac is None else Ac, dtype=float)
        nc = Ac_arr.shape[0] if Ac_arr.size else 0
        given = {"Ac": Ac_arr, "Bc": Bc, "Cc": Cc}
        shapes = {"Ac": (nc, nc), "Bc": (nc, p), "Cc": (m, nc)}
        mats = {}
        for k, shp in shapes.items():
            M = np.asarray(given[k], dtype=float) if nc else np.zeros(shp)
            if M.shape != shp:
                raise InputError(f"{k} must be {shp[0]}×{shp[1]} (from nc={nc} and Dc {m}×{p}), "
                                 f"found {'×'.join(map(str, M.shape))}", field=k)
            mats[k] = M
        Fbar = np.block([[Dc, mats["Cc"]], [mats["Bc"], mats["Ac"]]])
        return cls("dof", Fbar, m, p)

    @classmethod
    def from_Fbar(cls, Fbar, m: int, p: int, kind: str | None = None) -> "Controller":
        """A controller from its (augmented) static gain F̄.

        Parameters
        ----------
        Fbar : array_like
            The (m + n_c) × (p + n_c) gain.
        m, p : int
            Inputs and measured outputs of the unaugmented plant.
        kind : str or None
            ``"sof"`` or ``"dof"``; None: SOF when F̄ is m × p, DOF otherwise.

        Returns
        -------
        Controller

        Raises
        ------
        InputError
            An unknown ``kind`` or a gain that does not fit m and p (field ``controller``), an SOF gain that
            is not m × p (field ``gain``), a NaN or Inf entry.
        """
        Fbar = np.asarray(Fbar, dtype=float)
        if kind is None:
            kind = "sof" if Fbar.shape == (m, p) else "dof"
        return cls(kind, Fbar, int(m), int(p))

    @classmethod
    def coerce(cls, value, m: int, p: int) -> "Controller":
        """A Controller from what users pass.

        Parameters
        ----------
        value : Controller, Mapping or array_like
            A Controller (returned as is), a certificate's controller mapping (``{"kind": "sof", "F": ..}``
            / ``{"kind": "dof", "Ac": .., ...}``, read by :meth:`from_dict`) or an m × p SOF gain.
        m, p : int
            Inputs and measured outputs of the plant (the shape a bare gain must have).

        Returns
        -------
        Controller

        Raises
        ------
        InputError
            As :meth:`from_dict` for a mapping, as :meth:`from_Fbar` for a gain that is not m × p (field
            ``controller`` or ``gain``).
        """
        if isinstance(value, Controller):
            return value
        if isinstance(value, Mapping):
            return cls.from_dict(value)
        return cls.from_Fbar(value, m, p, "sof")

    @classmethod
    def from_dict(cls, data: Mapping) -> "Controller":
        """Inverse of :meth:`to_dict` (the certificate's ``controller`` object).

        Parameters
        ----------
        data : Mapping
            ``{"kind": "sof", "F": ...}`` or ``{"kind": "dof", "Ac": ..., "Bc": ..., "Cc": ..., "Dc": ...}``
            (``nc`` is not read: it follows from ``Ac``).

        Returns
        -------
        Controller

        Raises
        ------
        InputError
            A missing or unknown ``kind`` (field ``controller.kind``), or a matrix as :meth:`sof` /
            :meth:`dof` refuse it.
        KeyError
            ``F`` (SOF) or ``Dc`` (DOF) is missing.
        """
        if ControllerKind.parse(data.get("kind"), "controller.kind").is_dof:
            return cls.dof(data.get("Ac"), data.get("Bc"), data.get("Cc"), data["Dc"])
        return cls.sof(data["F"])

    # -- views ----------------------------------------------------------------------------------
    @property
    def nc(self) -> int:
        """Controller order (0 for SOF)."""
        return self.Fbar.shape[0] - self.m

    @property
    def is_dof(self) -> bool:
        """True for a dynamic controller."""
        return self.kind == "dof"

    @property
    def F(self) -> np.ndarray:
        """The gain closing the plant the LMI is written for (F for SOF, F̄ for DOF)."""
        return self.Fbar

    @property
    def Dc(self) -> np.ndarray:
        """D_c: the m × p block of F̄ (F itself for SOF)."""
        return self.Fbar[: self.m, : self.p]

    @property
    def Cc(self) -> np.ndarray:
        """C_c: the m × n_c block of F̄ (m × 0 for SOF)."""
        return self.Fbar[: self.m, self.p:]

    @property
    def Bc(self) -> np.ndarray:
        """B_c: the n_c × p block of F̄ (0 × p for SOF)."""
        return self.Fbar[self.m:, : self.p]

    @property
    def Ac(self) -> np.ndarray:
        """A_c: the n_c × n_c block of F̄ (0 × 0 for SOF)."""
        return self.Fbar[self.m:, self.p:]

    def collapsed(self, rtol: float = 1e-9) -> bool:
        """Whether B_c = C_c = 0, so that the controller acts as the static gain D_c.

        Parameters
        ----------
        rtol : float
            Tolerance relative to max(1, ‖F̄‖_max).

        Returns
        -------
        bool
            True also for an SOF controller (no B_c, C_c).
        """
        scale = max(1.0, float(np.abs(self.Fbar).max(initial=0.0)))
        return bool(np.abs(self.Bc).max(initial=0) <= rtol * scale and np.abs(self.Cc).max(initial=0) <= rtol * scale)

    def plant(self, system):
        """The plant the LMI is written for.

        Parameters
        ----------
        system : System
            The unaugmented plant.

        Returns
        -------
        System
            ``system`` itself (SOF), or its augmentation by n_c controller states (DOF).
        """

        return augment(system, self.nc) if self.is_dof else system

    def with_gain(self, Fbar) -> "Controller":
        """The same kind and sizes with another gain.

        Parameters
        ----------
        Fbar : array_like
            The new (m + n_c) × (p + n_c) gain.

        Returns
        -------
        Controller

        Raises
        ------
        InputError
            The gain does not fit m and p (field ``controller`` or ``gain``) or has a NaN or Inf entry.
        """
        return Controller(self.kind, Fbar, self.m, self.p)

    # -- the certificate's controller object, read like a mapping -------------------------------
    def __getitem__(self, key: str):
        """``controller["kind"]``, ``["F"]`` (SOF), ``["nc"]``, ``["Ac"]`` … (DOF): the keys of the
        certificate's ``controller`` object (:meth:`to_dict`), as arrays."""
        return self._fields()[key]

    def get(self, key: str, default=None):
        """The value of one key of the certificate's ``controller`` object, or ``default``.

        Parameters
        ----------
        key : str
            ``"kind"``, ``"F"`` (SOF); ``"kind"``, ``"nc"``, ``"Ac"``, ``"Bc"``, ``"Cc"``, ``"Dc"`` (DOF).
        default : object
            Returned when the controller has no such key.

        Returns
        -------
        object
            The kind string, the order, or an array.
        """
        return self._fields().get(key, default)

    def keys(self):
        """The keys of the certificate's ``controller`` object (as :meth:`to_dict`).

        Returns
        -------
        KeysView of str
        """
        return self._fields().keys()

    def items(self):
        """The (key, value) pairs of the certificate's ``controller`` object, the matrices as arrays.

        Returns
        -------
        ItemsView
        """
        return self._fields().items()

    def __contains__(self, key) -> bool:
        return key in self._fields()

    def _fields(self) -> dict[str, Any]:
        if not self.is_dof:
            return {"kind": "sof", "F": self.Fbar}
        return {"kind": "dof", "nc": self.nc, "Ac": self.Ac, "Bc": self.Bc, "Cc": self.Cc, "Dc": self.Dc}

    def to_dict(self) -> dict[str, Any]:
        """The certificate's ``controller`` object.

        Returns
        -------
        dict
            ``{"kind": "sof", "F": ...}`` or ``{"kind": "dof", "nc": ..., "Ac": ..., "Bc": ..., "Cc": ...,
            "Dc": ...}``, the matrices as nested lists.
        """
        if not self.is_dof:
            return {"kind": "sof", "F": self.Fbar.tolist()}
        return {"kind": "dof", "nc": self.nc, "Ac": self.Ac.tolist(), "Bc": self.Bc.tolist(),
                "Cc": self.Cc.tolist(), "Dc": self.Dc.tolist()}

    def __repr__(self) -> str:
        if self.is_dof:
            return f"Controller.dof(nc={self.nc}, m={self.m}, p={self.p}, collapsed={self.collapsed()})"
        return f"Controller.sof(F={np.array2string(self.Fbar, precision=4)})"


@dataclasses.dataclass(frozen=True, eq=False)
class LKPoint:
    """One point of an LMI problem: the LK matrices by name, γ², and the gain F̄ they go with.

    Attributes
    ----------
    mats : Mapping of str to ndarray or None
        The condition's matrices by name (``"P"``, ``"Q"``, ``"R"``, ``"S"`` for the paper's conditions;
        a condition that has no Q maps it to None or omits it), as float arrays.
    gamma2 : float or None
        γ²; None when the solver returned no value.
    F : ndarray or None
        The gain F̄ the matrices go with (None when not given).
    """

    mats: Mapping[str, np.ndarray | None]
    gamma2: float | None
    F: np.ndarray | None = None

    def __getitem__(self, name: str) -> np.ndarray | None:
        return self.mats.get(name)

    def get(self, name: str, default=None):
        """The matrix named ``name``, or ``default``.

        Parameters
        ----------
        name : str
            A matrix name of the condition (``"P"``, ``"Q"``, ...).
        default : object
            Returned when the point has no such matrix.

        Returns
        -------
        ndarray or None or object
        """
        return self.mats.get(name, default)

    @property
    def P(self):
        """The matrix ``"P"`` (None when absent)."""
        return self.mats.get("P")

    @property
    def Q(self):
        """The matrix ``"Q"`` (None when absent or when the condition has no Q)."""
        return self.mats.get("Q")

    @property
    def R(self):
        """The matrix ``"R"`` (None when absent)."""
        return self.mats.get("R")

    @property
    def S(self):
        """The matrix ``"S"`` (None when absent)."""
        return self.mats.get("S")

    @property
    def gamma(self) -> float | None:
        """γ = √max(γ², 0); None when γ² is None or not finite."""
        return None if self.gamma2 is None or not math.isfinite(self.gamma2) else math.sqrt(max(self.gamma2, 0.0))

    def complete(self, names) -> bool:
        """Whether every named matrix and γ² are present and finite.

        Parameters
        ----------
        names : iterable of str
            The matrix names to check.

        Returns
        -------
        bool
        """
        if self.gamma2 is None or not math.isfinite(self.gamma2):
            return False
        return all(self.mats.get(k) is not None and np.all(np.isfinite(self.mats[k])) for k in names)

    def symmetrized(self, names=None) -> "LKPoint":
        """The point with the named square matrices replaced by their symmetric parts (x'Mx only sees (M + M')/2).

        Parameters
        ----------
        names : iterable of str or None
            The matrices to symmetrize (non-square ones are left as they are); None: every square matrix.

        Returns
        -------
        LKPoint
            A new point, γ² and F unchanged.
        """
        out = {}
        for k, M in self.mats.items():
            sym = M is not None and (names is None or k in names) and M.ndim == 2 and M.shape[0] == M.shape[1]
            out[k] = 0.5 * (M + M.T) if sym else M
        return LKPoint(out, self.gamma2, self.F)

    def congruence(self, T, names=None) -> "LKPoint":
        """The point in other state coordinates: M ↦ T' M T for the named matrices, then symmetrized.

        Parameters
        ----------
        T : array_like
            The change of state coordinates x = T x̃ (n × n).
        names : iterable of str or None
            The matrices to transform; None: every matrix.

        Returns
        -------
        LKPoint
            A new point, γ² and F unchanged.
        """
        T = np.asarray(T, float)
        out = {k: (T.T @ M @ T if M is not None and (names is None or k in names) else M) for k, M in self.mats.items()}
        return LKPoint(out, self.gamma2, self.F).symmetrized(names)

    def replace(self, **kw) -> "LKPoint":
        """A copy with some fields replaced.

        Parameters
        ----------
        **kw
            New values of ``mats``, ``gamma2`` or ``F``.

        Returns
        -------
        LKPoint
        """
        return dataclasses.replace(self, **kw)

    def values(self) -> dict:
        """The point as one dict (the form the descent and :func:`jaxdelay.lmi.analysis.certify_values` take).

        Returns
        -------
        dict
            Name → matrix, plus ``"gamma2"`` → γ².
        """
        return {**self.mats, "gamma2": self.gamma2}


@dataclasses.dataclass
class SolveCount:
    """SDPs set up and solver calls made by one piece of work.

    Attributes
    ----------
    sdp : int
        SDPs set up.
    calls : int
        Solver calls made (fallbacks to another solver included).
    """

    sdp: int = 0
    calls: int = 0

    def add(self, attempts=(), sdp: int = 1) -> "SolveCount":
        """Record one SDP (or ``sdp`` of them) and its solver attempts, in place.

        Parameters
        ----------
        attempts : sized
            The solver attempts of the SDP (each counts as one call).
        sdp : int
            SDPs to add.

        Returns
        -------
        SolveCount
            This count (for chaining).
        """
        self.sdp += sdp
        self.calls += len(attempts)
        return self

    def __iadd__(self, other: "SolveCount") -> "SolveCount":
        self.sdp += other.sdp
        self.calls += other.calls
        return self


class Status(_StrEnum):
    """The four statuses of a grid point, an analysis and a design (the sweep file format's ``status``).

    Every detailed outcome (:class:`Outcome`) maps to one of them. A ``str`` enum: it equals, prints
    and serialises as its value.

    Examples
    --------
    >>> Status.CERTIFIED == "certified", Status("infeasible").meaning.split(":")[0]
    (True, 'proven impossible')
    """

    CERTIFIED = "certified"
    INFEASIBLE = "infeasible"
    NOT_CERTIFIED = "not_certified"
    ERROR = "error"

    @property
    def meaning(self) -> str:
        """What the status means, in words (the README's status line)."""
        return _MEANING[self]



_MEANING = {
    Status.CERTIFIED: "an LMI certificate exists and the exact verifier accepted it",
    Status.INFEASIBLE: "proven impossible: a necessary condition fails (instability at a constant delay ≤ h_max, "
                       "or a constant-delay H∞ norm above γ)",
    Status.NOT_CERTIFIED: "the LMI failed, but nothing proves impossibility",
    Status.ERROR: "could not be decided (the message says why)",
}


class Outcome(_StrEnum):
    """What a design or an analysis ended with, in detail; :attr:`status` is its :class:`Status`.

    The model is Diffrax's ``RESULTS``: one enumeration, each member with a message, shared by every
    method, the sweeps, the certificates' provenance and the CLI. A ``str`` enum whose values are the
    strings the JSON output has always carried (``"certified"``, ``"infeasible_start"``, ...).

    Examples
    --------
    >>> Outcome.NO_START.status, Outcome.NO_START == "infeasible_start"
    (<Status.NOT_CERTIFIED: 'not_certified'>, True)
    """

    CERTIFIED = "certified"
    NOT_CERTIFIED = "not_certified"
    ABOVE_TARGET = "above_target"
    NO_START = "infeasible_start"
    MAX_ITER = "max_iter"
    INFEASIBLE = "infeasible"
    ERROR = "error"

    @property
    def status(self) -> Status:
        """The :class:`Status` this outcome maps to."""
        return _OUTCOME_STATUS[self]

    @property
    def message(self) -> str:
        """What the outcome means, in words."""
        return _OUTCOME_MESSAGE[self]

    @property
    def meaning(self) -> str:
        """The meaning of its :class:`Status` (as ``Status.meaning``)."""
        return self.status.meaning

    @property
    def certified(self) -> bool:
        """True for :attr:`CERTIFIED` only."""
        return self is Outcome.CERTIFIED



_OUTCOME_STATUS = {
    Outcome.CERTIFIED: Status.CERTIFIED, Outcome.NOT_CERTIFIED: Status.NOT_CERTIFIED,
    Outcome.ABOVE_TARGET: Status.NOT_CERTIFIED, Outcome.NO_START: Status.NOT_CERTIFIED,
    Outcome.MAX_ITER: Status.NOT_CERTIFIED, Outcome.INFEASIBLE: Status.INFEASIBLE, Outcome.ERROR: Status.ERROR,
}
_OUTCOME_MESSAGE = {
    Outcome.CERTIFIED: "certified: the exact verifier accepted the certificate",
    Outcome.NOT_CERTIFIED: "not certified: no certificate the exact verifier accepts was found",
    Outcome.ABOVE_TARGET: "not certified at the requested γ: the best certificate found is above it",
    Outcome.NO_START: "not certified: no starting controller could be certified at this h_max",
    Outcome.MAX_ITER: "not certified: the iteration budget ran out before a certificate was found",
    Outcome.INFEASIBLE: "infeasible: a necessary condition fails for this controller",
    Outcome.ERROR: "error: the problem could not be decided",
}


class Stop(_StrEnum):
    """Why a descent stopped (the ``stop`` of a design's :class:`~jaxdelay.synthesis.Convergence`)."""

    CONVERGED = "converged"
    BUDGET = "budget"
    TARGET = "target"
    REJECTED = "rejected"
    STALLED = "stalled"

    @property
    def message(self) -> str:
        """Why the descent stopped, in words."""
        return _STOP_MESSAGE[self]



_STOP_MESSAGE = {
    Stop.CONVERGED: "converged: γ stopped falling (stationarity measure below its thresholds)",
    Stop.BUDGET: "stopped at the iteration budget",
    Stop.TARGET: "stopped: the requested γ was reached",
    Stop.REJECTED: "stalled: four steps in a row were rejected (no decrease found at any trust weight)",
    Stop.STALLED: "stopped: the budget left could not lower γ by a quarter percent at the recent rate of decrease",
}
