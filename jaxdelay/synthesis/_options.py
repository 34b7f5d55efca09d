"""How :func:`jaxdelay.synthesis.design` searches: one frozen, validated options object.

The problem (system, h_max, d, γ, controller kind and order, condition) stays in ``design``'s own
arguments; everything about the search is here, checked once at construction. Each method refuses
the options it would ignore (:meth:`DesignOptions.check_for`), so a typo'd combination is an error
naming the option, not a silently different design.
"""
from __future__ import annotations

import dataclasses
import math
from typing import Any, Callable

from ..errors import InputError

METHODS = ("default", "paper")
GAIN_BOUND_KINDS = ("spectral", "trace")
# the options only the default method uses, with their defaults (method="paper" refuses other values)
DEFAULT_ONLY = {"warm_start": None, "seed": 0, "starts": 3, "explore": True, "dynamics": None}


@dataclasses.dataclass(frozen=True, eq=False)
class DesignOptions:
    """The search options of :func:`jaxdelay.synthesis.design`.

    Attributes
    ----------
    method : ``"default"`` (screened starts + monotone convex-overbounding descent) or ``"paper"``
        (Algorithm 1, :class:`jaxdelay.synthesis.Algorithm1`).
    max_iter : descent iterations in all (default 60, DOF: half for its SOF stage); Algorithm 1: k_max
        (default 3000).
    gain_bound, gain_bound_kind : optional F'F < αI (``"spectral"``) or trace(F'F) < α (``"trace"``).
    decay : optional decay rate σ ≥ 0: the (1,1) block gets +σP during the design (eq. 29's shift);
        the certificate itself is of the unshifted condition.
    progress : callable receiving dicts with ``iteration, gamma, lambda, phase``.

    Default method only (``method="paper"`` refuses values other than these defaults):

    warm_start : a previous DesignResult or Certificate (its gain is tried first).
    seed, starts : the random screen's seed and how many certified starts are probed.
    explore : False descends from a certifying warm start only (no screen, no continuation).
    dynamics : DOF only: also run the dynamics-started design (a fixed-order controller minimising
        the largest constant-delay H∞ norm of its damping-shifted loops, :func:`jaxdelay.norm_design`,
        certified by a balanced fixed-controller SDP, then the descent) and return the better of it
        and the SOF-started design, with both γ in ``extra`` (:class:`jaxdelay.synthesis.NormDesign`). None (the default) means on for a DOF
        design; False asks for the SOF-started design only; True for a static controller is an error.

    Set by the engine (:func:`jaxdelay.synthesis._design.run_design`) from the problem, not by users:

    structure : the problem's bound :class:`~jaxdelay.structures.ControllerStructure` when it fixes some
        entries (the descent then moves θ of F̄(θ) only, starts are drawn in it); None: every entry free.

    Examples
    --------
    >>> opts = DesignOptions(max_iter=20, starts=2)
    >>> opts.with_(explore=False).explore
    False
    """

    method: str = "default"
    max_iter: int | None = None
    gain_bound: float | None = None
    gain_bound_kind: str = "spectral"
    decay: float | None = None
    progress: Callable[[dict], Any] | None = None
    warm_start: Any = None
    seed: int = 0
    starts: int = 3
    explore: bool = True
    dynamics: bool | None = None
    structure: Any = None

    def __post_init__(self):
        if self.dynamics not in (None, True, False):
            raise InputError(f"dynamics must be True, False or None (on for DOF), got {self.dynamics!r}",
                             field="dynamics")
        if self.method not in METHODS:
            raise InputError(f"method must be 'default' or 'paper', got {self.method!r}", field="method")
        if self.gain_bound is not None and not (math.isfinite(self.gain_bound) and self.gain_bound > 0):
            raise InputError(f"gain_bound must be a finite number > 0, got {self.gain_bound}", field="gain_bound")
        if self.gain_bound_kind not in GAIN_BOUND_KINDS:
            raise InputError("gain_bound_kind must be 'spectral' (F'F < αI) or 'trace' (trace F'F < α), "
                             f"got {self.gain_bound_kind!r}", field="gain_bound_kind")
        if self.decay is not None and not (math.isfinite(self.decay) and self.decay >= 0):
            raise InputError(f"decay must be a finite number >= 0, got {self.decay}", field="decay")
        if self.progress is not None and not callable(self.progress):
            raise InputError(f"progress must be a callable (or None), got {self.progress!r}", field="progress")
        if self.method == "paper":
            ignored = [k for k, dflt in DEFAULT_ONLY.items() if not _is_default(getattr(self, k), dflt)]
            if ignored:
                raise InputError(f"method='paper' (Algorithm 1 from F₀ = 0) does not use {', '.join(ignored)}; "
                                 "drop them or use method='default'", field=ignored[0])

    @classmethod
    def fields(cls) -> tuple[str, ...]:
        """The option names, in declaration order.

        Returns
        -------
        tuple of str
        """
        return tuple(f.name for f in dataclasses.fields(cls))

    @classmethod
    def from_keywords(cls, options: "DesignOptions | None" = None, **kw) -> "DesignOptions":
        """The options of either form :func:`design` accepts: an options object or keywords.

        Parameters
        ----------
        options : DesignOptions or None
            Returned as is when given (then every keyword must be left at its default).
        **kw
            The option fields, used when ``options`` is None.

        Returns
        -------
        DesignOptions

        Raises
        ------
        InputError
            ``options`` is not a DesignOptions (field ``options``); a keyword given besides ``options`` with
            a non-default value (that field); an option the constructor refuses.
        """
        if options is None:
            return cls(**kw)
        if not isinstance(options, DesignOptions):
            raise InputError(f"options must be a DesignOptions, got {type(options).__name__}", field="options")
        defaults = cls()
        clash = [k for k, v in kw.items() if not _is_default(v, getattr(defaults, k))]
        if clash:
            raise InputError(f"{', '.join(clash)} given both as keyword and in options=; give each once", field=clash[0])
        return options

    def check_for(self, dof: bool) -> "DesignOptions":
        """Refuse what a controller kind would ignore (``dynamics`` is for DOF designs only).

        Parameters
        ----------
        dof : bool
            True for a dynamic controller.

        Returns
        -------
        DesignOptions
            These options, unchanged.

        Raises
        ------
        InputError
            ``dynamics`` for an SOF design (field ``dynamics``).
        """
        if self.dynamics is True and not dof:
            raise InputError("dynamics (the dynamics-started design) is for controller='dof' only", field="dynamics")
        return self

    def with_(self, **changes) -> "DesignOptions":
        """A copy with some options changed, validated again.

        Parameters
        ----------
        **changes
            New values of the fields.

        Returns
        -------
        DesignOptions
        """
        return dataclasses.replace(self, **changes)

    def dynamics_on(self, dof: bool) -> bool:
        """Whether a design of this kind runs the dynamics-started design.

        Parameters
        ----------
        dof : bool
            True for a dynamic controller.

        Returns
        -------
        bool
            True for a DOF design unless ``dynamics`` is False (None, the default, means on for DOF).
        """
        return bool(dof) and self.dynamics is not False

    def budget(self, default: int) -> int:
        """The iteration budget.

        Parameters
        ----------
        default : int
            The method's default budget.

        Returns
        -------
        int
            ``max_iter``, or ``default`` when it is None.
        """
        return default if self.max_iter is None else int(self.max_iter)


def _is_default(value, default) -> bool:
    return value is None if default is None else bool(value == default)


@dataclasses.dataclass(frozen=True, eq=False)
class DescentOptions:
    """The step options of one run of :func:`jaxdelay.synthesis._default.descend`.

    Attributes
    ----------
    max_iter : steps at most.
    tol : replaces ``RTOL_WINDOW`` in the convergence test (:func:`._default.converged`) when given.
    stall : when given, the descent also stops (``converged``, ``stalled`` in its info) once γ fell by less than
        this (relative) over the last ``WINDOW`` accepted steps, whatever its last step.
    gamma_target : stop once γ ≤ this.
    gain_bound, gain_bound_kind, decay, progress : as in :class:`DesignOptions`.
    chain : the solver chain of the step SDPs.
    it0, label : the iteration number the log and progress entries count from, and their ``phase``.
    structure : as in :class:`DesignOptions`: each step's gain is F̄(θ) of this bound structure (None: free).
    """

    max_iter: int = 60
    tol: float | None = None
    stall: float | None = None
    gamma_target: float | None = None
    gain_bound: float | None = None
    gain_bound_kind: str = "spectral"
    decay: float | None = None
    progress: Callable[[dict], Any] | None = None
    chain: tuple = ("CLARABEL",)
    it0: int = 0
    label: str = "descent"
    structure: Any = None

    @classmethod
    def of(cls, design: DesignOptions, **changes) -> "DescentOptions":
        """The descent options a design's ``design`` options imply (gain bound, decay, progress), with ``changes``."""
        changes.setdefault("structure", design.structure)
        return cls(gain_bound=design.gain_bound, gain_bound_kind=design.gain_bound_kind, decay=design.decay,
                   progress=design.progress, **changes)

    def with_(self, **changes) -> "DescentOptions":
        return dataclasses.replace(self, **changes)

    @property
    def bound_kind(self) -> str | None:
        """The gain bound's kind, None when there is no gain bound (the step's cache key)."""
        return self.gain_bound_kind if self.gain_bound is not None else None
