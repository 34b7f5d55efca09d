"""What an LMI condition is, and the registry that names them.

A :class:`Condition` is one LMI family (the paper's Jensen-based Theorem 1 / Corollary 1, and
further families added as modules of this package) together with whether it uses a delay-rate
bound d. It says which Lyapunov–Krasovskii matrices it has, which matrices must be positive
definite, which must be negative definite at each vertex, and which scalar coefficients h_max and
d enter through (so that cvxpy problems stay DPP: every coefficient becomes one ``Parameter``).
Every solver, the descent and the exact verifier call these methods; none of them knows a
family's formula.

To add a family: write a module in this package with a subclass of :class:`Condition` decorated
with :func:`register`; it is found by name in certificates, sweep specs and on the command line
without touching any caller.
"""
from __future__ import annotations

import abc
import dataclasses
import importlib
import pkgutil
import re
from typing import Any, ClassVar

from ...errors import InputError


@dataclasses.dataclass(frozen=True)
class LKVar:
    """One decision matrix of a condition.

    Attributes
    ----------
    name : str
        Its key in certificates (``"P"``, ``"Q"``, ...).
    rows, cols : int
        Its size as a multiple of the plant order n (``rows``·n × ``cols``·n).
    symmetric : bool
        Whether it is symmetric.
    positive : bool
        Whether it must be positive definite.
    """

    name: str
    rows: int = 1
    cols: int = 1
    symmetric: bool = True
    positive: bool = True

    def shape(self, n: int) -> tuple[int, int]:
        """Its shape for plant order ``n``.

        Parameters
        ----------
        n : int
            The plant order (of the augmented plant for DOF).

        Returns
        -------
        tuple of int
            (rows·n, cols·n).
        """
        return (self.rows * n, self.cols * n)


@dataclasses.dataclass(frozen=True)
class Condition(abc.ABC):
    """An LMI condition for H∞ performance of the closed loop at every vertex.

    Attributes
    ----------
    rate_bound : True when the condition uses a bound ḣ ≤ d (Theorem 1 type), False when it holds
        for any delay rate (Corollary 1 type).
    dof : True when it is applied to the augmented plant of a dynamic controller (only changes the
        name of the paper's conditions: theorem2/corollary2).
    d_min : the lower delay-rate bound of the two-sided form d_min ≤ ḣ ≤ d (None: ḣ unbounded below,
        the paper's setting). Only families with ``supports_d_min`` accept it (:meth:`with_d_min`);
        it is data of the condition, like ``rate_bound``, so every solver, the descent and the
        verifier see it through the condition's own methods.
    """

    rate_bound: bool
    dof: bool = False
    d_min: float | None = None

    family: ClassVar[str] = ""
    supports_d_min: ClassVar[bool] = False  # a family with a two-sided form d_min ≤ ḣ ≤ d sets True

    # -- naming ---------------------------------------------------------------------------------
    @classmethod
    @abc.abstractmethod
    def parse(cls, name: str, *, dof: bool, d: float | None, source=None, field="condition") -> "Condition | None":
        """The condition of this family called ``name`` (None when the name is not this family's).

        Parameters
        ----------
        name : str
            The name given by the user (``"wirtinger"``, ``"bessel-legendre-2"``, ``"theorem1"``, ...).
        dof : bool
            For a dynamic controller (the augmented plant).
        d : float or None
            The delay-rate bound (None: any rate).
        source, field : str, optional
            Where the name came from, for error messages.

        Returns
        -------
        Condition or None

        Raises
        ------
        InputError
            When the name is this family's but inconsistent with ``dof`` or ``d``.
        """

    @classmethod
    @abc.abstractmethod
    def names_accepted(cls) -> tuple[str, ...]:
        """The names (or name patterns, e.g. ``bessel-legendre-N``) this family answers to.

        Returns
        -------
        tuple of str
        """

    @property
    @abc.abstractmethod
    def name(self) -> str:
        """The value of ``condition`` in certificates and sweep specs."""

    @property
    def title(self) -> str:
        """How the condition is called in prose (the paper's "Theorem 1", …); default: its name."""
        return self.name

    @property
    def label(self) -> str:
        """Human-readable: the name plus the rate setting."""
        if self.d_min is not None:
            return f"{self.name} ({self.d_min:g} ≤ ḣ ≤ d)"
        return f"{self.name} ({'ḣ ≤ d' if self.rate_bound else 'any delay rate'})"

    @property
    def two_sided(self) -> bool:
        """The condition uses a lower rate bound d_min ≤ ḣ as well as ḣ ≤ d."""
        return self.d_min is not None

    def with_rate(self, rate_bound: bool) -> "Condition":
        # the any-rate form covers every rate: it has no lower bound either
        """The same condition with the rate setting ``rate_bound`` (the any-rate form drops ``d_min`` too).

        Parameters
        ----------
        rate_bound : bool
            True: ḣ ≤ d (Theorem 1 type); False: any delay rate (Corollary 1 type).

        Returns
        -------
        Condition
        """
        return dataclasses.replace(self, rate_bound=rate_bound, d_min=self.d_min if rate_bound else None)

    def one_sided(self) -> "Condition":
        """The same condition with ḣ unbounded below (d_min dropped).

        Returns
        -------
        Condition
        """
        return dataclasses.replace(self, d_min=None)

    def with_d_min(self, d_min, *, d, source=None, field: str = "d_min") -> "Condition":
        """The two-sided form d_min ≤ ḣ ≤ d of this condition (``d_min`` None: this condition unchanged).

        Parameters
        ----------
        d_min : float or None
            The lower delay-rate bound.
        d : float or None
            The upper delay-rate bound (required with ``d_min``).
        source, field : str, optional
            For error messages.

        Returns
        -------
        Condition

        Raises
        ------
        InputError
            Naming ``field``, when d_min is not a finite number, d is missing, d_min > d, or this family has
            no two-sided form (the paper's Theorem 1 / Corollary 1 and their DOF names).
        """
        if d_min is None:
            return self
        import math

        if isinstance(d_min, bool) or not isinstance(d_min, (int, float)) or not math.isfinite(float(d_min)):
            raise InputError(f"d_min must be a finite number (a lower bound on the delay rate), got {d_min!r}", source, field)
        d_min = float(d_min)
        if not self.supports_d_min:
            two = ", ".join(n for c in families().values() if c.supports_d_min for n in c.names_accepted())
            raise InputError(f"{self.name} has no lower delay-rate bound; d_min needs a two-sided condition "
                             f"({two})", source, field)
        if d is None:
            raise InputError("d_min needs an upper delay-rate bound d as well", source, field)
        if d_min > d:
            raise InputError(f"d_min = {d_min:g} must be <= d = {d:g}", source, field)
        return dataclasses.replace(self, rate_bound=True, d_min=d_min)

    def for_controller(self, dof: bool) -> "Condition":
        """The same condition for a static (``dof`` False) or dynamic controller.

        Parameters
        ----------
        dof : bool

        Returns
        -------
        Condition
        """
        return dataclasses.replace(self, dof=dof)

    def resolve_rate(self, d: float | None) -> tuple["Condition", float | None, list[str]]:
        """The condition actually used at rate bound ``d`` (the d ≥ 1 rule, docs/certificate-conditions.md).

        With d ≥ 1 the term −(1 − d)Q of the rate-bounded conditions is positive semidefinite, so Q
        only adds to the diagonal and the condition holds only if its any-rate version does
        (Q = 0): that version is used, and it covers any delay rate.

        Parameters
        ----------
        d : float or None
            The requested rate bound.

        Returns
        -------
        (Condition, float or None, list of str)
            The condition, the d it uses, and notes saying what was changed.
        """
        if d is None:
            return self.with_rate(False), None, []
        if self.d_min is not None:  # two-sided: the corners ḣ ∈ {d_min, d} are checked for any d
            return self, float(d), []
        if d >= 1:
            anyrate = self.with_rate(False)
            return anyrate, None, [
                f"d = {d:g} >= 1: the Q term of {self.with_rate(True).title} cannot help, so {anyrate.title} "
                f"({anyrate.name}, any delay rate) is used"]
        return self.with_rate(True), float(d), []

    def for_data(self, data) -> "Condition":
        """The condition a certificate file's data claims under this condition's name.

        Parameters
        ----------
        data : Mapping
            The certificate's JSON object.

        Returns
        -------
        Condition
            This one, unless the family has kept an older formulation that it recognises by the matrices'
            shapes (``bessel-legendre-N``, :mod:`.legacy_bessel_legendre`).
        """
        return self

    # -- the LMI --------------------------------------------------------------------------------
    @abc.abstractmethod
    def variables(self) -> tuple[LKVar, ...]:
        """The LK decision matrices, in certificate order.

        Returns
        -------
        tuple of LKVar
        """

    def names(self) -> tuple[str, ...]:
        """The names of the LK decision matrices, in certificate order.

        Returns
        -------
        tuple of str
        """
        return tuple(v.name for v in self.variables())

    @abc.abstractmethod
    def coefficients(self, h_max, d, ops) -> dict[str, Any]:
        """The scalars h_max and d enter through, in ``ops``' arithmetic (e.g. h_max⁻², 1 − d).

        Parameters
        ----------
        h_max : float
        d : float or None
        ops : Ops
            The arithmetic (:data:`NUMPY`, :data:`EXACT`, JAX or cvxpy).

        Returns
        -------
        dict
            ``{name: scalar}``, passed to :meth:`negative` as ``coef``.
        """

    def coefficient_signs(self) -> dict[str, bool]:
        """Which coefficients are nonnegative for every admissible (h_max, d) (cvxpy sign hints).

        Returns
        -------
        dict
            ``{name: bool}``.
        """
        return {}

    def positive(self, lk, ops) -> list[tuple[str, Any]]:
        """(label, matrix) pairs that must be positive definite. Default: the positive LK matrices.

        Parameters
        ----------
        lk : mapping
            LK matrix by name.
        ops : Ops
            The arithmetic.

        Returns
        -------
        list of (str, matrix)
        """
        return [(v.name, lk[v.name]) for v in self.variables() if v.positive]

    @abc.abstractmethod
    def negative(self, vertex, F, lk, coef, gamma2, *, shift=None, ops) -> list[tuple[str, Any]]:
        """(label, matrix) pairs that must be negative definite at one vertex.

        Parameters
        ----------
        vertex : Vertex
            A vertex of the plant the gain closes (augmented for DOF).
        F : array or cvxpy expression
            The gain.
        lk : mapping
            Name → LK matrix (arrays, Fraction arrays or cvxpy expressions).
        coef : mapping
            Returned by :meth:`coefficients` (or cvxpy Parameters with its keys).
        gamma2 : scalar
            γ².
        shift : scalar, optional
            Decay-rate shift λ: −λP is added to the x(t) block (Algorithm 1's Σ/Ψ).
        ops : Ops
            The arithmetic.

        Returns
        -------
        list of (str, matrix)
        """

    # -- embedding ------------------------------------------------------------------------------
    def level(self) -> int | None:
        """Place in the chain Jensen (the paper's, −1) ⊂ Bessel–Legendre order 0 ⊂ order 1 ⊂ … that
        :meth:`embed` maps along.

        Returns
        -------
        int or None
            None for a family outside the chain.
        """
        return None

    def embed(self, lk, source: "Condition", *, h_max: float, delta: float) -> dict | None:
        """LK matrices of this condition built from a certificate ``lk`` of the weaker ``source``, no solver.

        ``delta`` > 0 sizes the new blocks (relative to S; small enough keeps the LMI strict: callers try a
        ladder and keep the first the exact verifier accepts). Default: only the condition itself, with an
        any-rate source's certificate given Q = δ·S.

        Parameters
        ----------
        lk : mapping
            The source certificate's LK matrices.
        source : Condition
            The condition ``lk`` satisfies.
        h_max : float
        delta : float
            Size of the new blocks.

        Returns
        -------
        dict or None
            None when this condition does not contain ``source`` (another controller kind, a rate-bounded
            source for an any-rate target, a stronger source).
        """
        if source.with_rate(self.rate_bound) != self or (source.rate_bound and not self.rate_bound):
            return None
        return _with_rate_terms(self, lk, source, delta)

    def proof_notes(self) -> list[str]:
        """What the vertex checks prove beyond the obvious (e.g. convexity in h(t)), for reports.

        Returns
        -------
        list of str
        """
        return []


def _with_rate_terms(target: Condition, lk, source: Condition, delta: float) -> dict:
    """``lk`` (as float arrays) with the Q term the target's rate setting needs: an any-rate certificate
    holds for the rate-bounded form with Q = δ·S (Q adds δ(x₀'Sx₀ − (1−d) x₁'Sx₁): a perturbation of
    order δ of a strict LMI)."""
    import numpy as np

    out = {k: np.asarray(v, float) for k, v in lk.items() if v is not None}
    if not source.rate_bound:
        out.pop("Q", None)
        if target.rate_bound:
            out["Q"] = delta * out["S"]
    return out


_FAMILIES: dict[str, type[Condition]] = {}
_LOADED = False


def register(cls: type[Condition]) -> type[Condition]:
    """Class decorator: make a condition family known by its ``family`` name.

    Parameters
    ----------
    cls : type
        A :class:`Condition` subclass with ``family`` set.

    Returns
    -------
    type
        ``cls``.

    Raises
    ------
    TypeError
        When ``cls.family`` is empty.
    """
    if not cls.family:
        raise TypeError(f"{cls.__name__} must set the class attribute 'family'")
    _FAMILIES[cls.family] = cls
    return cls


def _load_families() -> None:
    global _LOADED
    if _LOADED:
        return
    pkg = importlib.import_module(__package__)
    for mod in pkgutil.iter_modules(pkg.__path__):
        if not mod.name.startswith("_"):
            importlib.import_module(f"{__package__}.{mod.name}")
    _LOADED = True


def families() -> dict[str, type[Condition]]:
    """Every registered family, by name (the modules of :mod:`jaxdelay.lmi.conditions` are loaded first).

    Returns
    -------
    dict
        ``{family: Condition subclass}``.
    """
    _load_families()
    return dict(_FAMILIES)


def known_names() -> list[str]:
    """Names accepted wherever a condition is named (for error messages and --help).

    Returns
    -------
    list of str
    """
    out = []
    for cls in families().values():
        out += list(cls.names_accepted())
    return out


def get_condition(name: str | None = None, *, dof: bool = False, d: float | None = None,
                  source: str | None = None, field: str = "condition", d_min: float | None = None,
                  d_min_field: str = "d_min") -> Condition:
    """The condition called ``name`` (None: the paper's default for the controller and d).

    The rate setting follows ``d`` (given: rate-bounded; None: any rate); a paper name that fixes
    the controller kind or the rate (``theorem2`` …) must agree with ``dof`` and ``d``.

    Parameters
    ----------
    name : str, optional
        ``theorem1``, ``corollary1``, ``theorem2``, ``corollary2``, ``wirtinger``, ``bessel-legendre-N``
        (docs/certificate-conditions.md).
    dof : bool
        For a dynamic controller.
    d : float, optional
        The delay-rate bound ḣ ≤ d.
    source, field : str, optional
        For error messages.
    d_min : float, optional
        Asks for the two-sided form d_min ≤ ḣ ≤ d (:meth:`Condition.with_d_min`).
    d_min_field : str
        The field named in errors about ``d_min``.

    Returns
    -------
    Condition

    Raises
    ------
    InputError
        Naming ``source``/``field`` for unknown or inconsistent names.

    Examples
    --------
    >>> from jaxdelay.lmi.conditions import get_condition
    >>> get_condition("wirtinger", d=0.5).label
    'wirtinger (ḣ ≤ d)'
    """
    fams = families()
    if name is None:
        return fams["paper"](rate_bound=d is not None, dof=dof).with_d_min(d_min, d=d, source=source, field=d_min_field)
    if not isinstance(name, str):
        raise InputError(f"condition must be a string, got {name!r}", source, field)
    for cls in fams.values():
        cond = cls.parse(name, dof=dof, d=d, source=source, field=field)
        if cond is not None:
            return cond.with_d_min(d_min, d=d, source=source, field=d_min_field)
    raise InputError(f"unknown condition {name!r}; expected one of: {', '.join(known_names())}", source, field)


def parse_order(name: str, prefix: str) -> int | None:
    """N from ``prefix-N`` (N a non-negative integer), else None.

    Parameters
    ----------
    name : str
    prefix : str

    Returns
    -------
    int or None
    """
    m = re.fullmatch(re.escape(prefix) + r"-(\d+)", name)
    return int(m.group(1)) if m else None
