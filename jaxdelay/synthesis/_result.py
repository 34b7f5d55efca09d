"""The outcome of a design: the verified certificate and the record of how it was found."""
from __future__ import annotations

import dataclasses
from typing import Any

from ..certificate import Certificate
from ..types import Outcome, SolveCount, Stop


@dataclasses.dataclass(frozen=True)
class StartRecord:
    """Where a design started (each None where not recorded).

    Attributes
    ----------
    screened : int or None
        Starting gains screened.
    certified_starts : int or None
        Starts a fixed-gain SDP certified. From plant order 9 (the LMI's plant) these starts are only
        float-checked (``jaxdelay.synthesis._warm.RANK_BY_FLOAT_FROM_N``): they rank the candidates, and
        the exact verifier decides the certificate a design returns.
    chosen : str or None
        The origin of the start the design continued from (e.g. ``"norm design (...)"``).
    """

    screened: int | None = None
    certified_starts: int | None = None
    chosen: str | None = None

    @classmethod
    def of(cls, d: dict | None) -> "StartRecord | None":
        """The record of a result's ``start`` dict.

        Parameters
        ----------
        d : dict or None
            ``DesignResult.start``.

        Returns
        -------
        StartRecord or None
            None when ``d`` is None.
        """
        return None if d is None else cls(d.get("screened"), d.get("certified_starts"), d.get("chosen"))


@dataclasses.dataclass(frozen=True)
class Convergence:
    """What stopped a descent.

    Attributes
    ----------
    stop : Stop
        The reason (:class:`~jaxdelay.types.Stop`).
    window_change, last_step : float or None
        The relative γ change over the last window and in the last step.
    iterations, budget : int
        The iterations run and the budget.
    gamma_analysis, gamma : float or None
        The γ of the last fixed-gain analysis and of the result.
    text : str
        The same in words.
    """

    stop: Stop
    window_change: float | None
    last_step: float | None
    iterations: int
    budget: int
    gamma_analysis: float | None
    gamma: float | None
    text: str

    @classmethod
    def of(cls, d: dict | None) -> "Convergence | None":
        """The record of a result's ``convergence`` dict.

        Parameters
        ----------
        d : dict or None
            ``DesignResult.convergence`` (its ``stop`` a :class:`~jaxdelay.types.Stop` value).

        Returns
        -------
        Convergence or None
            None when ``d`` is None.
        """
        if d is None:
            return None
        return cls(Stop(d["stop"]), d.get("window_change"), d.get("last_step"), int(d.get("iterations", 0)),
                   int(d.get("budget", 0)), d.get("gamma_analysis"), d.get("gamma"), d.get("text", ""))


@dataclasses.dataclass(frozen=True)
class DesignRecord:
    """How a design was found, typed (:attr:`DesignResult.record`).

    Attributes
    ----------
    start : StartRecord or None
        Where it started.
    convergence : Convergence or None
        What stopped its descent.
    stages : list of dict
        The stages and wrappers that ran, one mapping each, in order.
    details : dict
        The per-method details (the result's ``extra``: the SOF stage of a DOF design, the norm design,
        the continuation in h_max, the runs of Algorithm 1 …).
    """

    start: StartRecord | None
    convergence: Convergence | None
    stages: list
    details: dict


@dataclasses.dataclass
class DesignResult:
    """Result of :func:`jaxdelay.synthesis.design` / :func:`design_max_h`.

    Attributes
    ----------
    certified : bool
        True only when ``certificate`` passed the exact verifier (:func:`jaxdelay.verify`).
    gamma, h_max, d : float or None
        When certified, the certificate's: γ bounds the L2 gain for every delay 0 < h(t) ≤ h_max (with
        ḣ ≤ d for Theorem 1/2).
    certificate : Certificate or None
        The certificate found (None when none); ``certified`` says whether it answers the problem.
    controller : Controller or None
        Its controller.
    status : Outcome
        ``certified``, ``not_certified``, ``above_target``, ``infeasible_start``, ``max_iter``, ``error``
        (:class:`~jaxdelay.types.Outcome`; a string set later is converted).
    reasons : list of str
        Why it is not certified.
    iterations : int
        Iterations run.
    gamma_history : list of float
        The γ of every accepted descent iteration (non-increasing for :class:`Descent`).
    log : list of dict
        One dict per iteration (for Algorithm 1: k, λ_k, the step statuses).
    convergence : dict or None
        What stopped the descent (:class:`Descent`): ``stop`` (``converged``, ``budget``, ``target``,
        ``rejected``), the relative γ change over the last window and of the last step, the γ of the last
        fixed-gain analysis, and ``text`` (e.g. "stopped at budget (60 iterations), still improving by
        0.4 % over the last 5 iterations"); typed in :attr:`record`.
    start : dict or None
        Where the design started (typed in :attr:`record`).
    solves : SolveCount
        Every SDP the design solved and its solver calls (a number is taken as the SDP count);
        ``sdp_solves`` (the JSON key) is its SDP count.
    wall_time : float
        Seconds.
    method, condition : str
        The method's and the condition's names.
    collapsed_to_sof : bool or None
        DOF: whether the controller acts as a static gain (B_c = C_c = 0).
    notes : list of str
        What the problem's resolution or the design changed.
    stages : list of dict
        The stages and wrappers that ran, in order.
    extra : dict
        What only some designs record (below).

    ``extra`` holds what only some designs record; :meth:`to_dict` (the CLI's ``--json``) puts its
    keys at the top level:

    - DOF, default method (when it ran its SOF stage): ``sof_gamma`` and ``sof_iterations`` (the SOF design the DOF one started
      from; ``iterations`` includes them), ``sof_started_gamma`` (γ of the design started from it);
      when the dynamics-started design ran (the default for DOF; not with ``dynamics=False`` nor along a
      sweep's warm starts): ``dynamics_started_gamma`` (None when it certified nothing), ``norm_design``
      (the norm design's lower bound, start, stability, evaluations, time and damping floor ``margin``)
      and, when it was continued in h_max, ``h_continuation`` ((h_max, γ) of every certified step).
    - :func:`design_max_h`: ``h_history`` (one entry per design: ``h_max, certified, gamma,
      iterations``) and ``h_upper_tried`` (the smallest h_max tried that did not certify, above the
      returned one: the search's bracket; None when none failed up to ``h_cap``).
    - ``method="paper"``: ``runs`` (each run of Algorithm 1: ``gamma, certified, iterations, reason``).
    """

    certified: bool
    gamma: float | None
    h_max: float | None
    d: float | None
    certificate: Certificate | None
    iterations: int
    gamma_history: list[float]
    status: str
    wall_time: float
    controller: dict | None
    reasons: list[str]
    method: str
    condition: str = ""
    solves: SolveCount = dataclasses.field(default_factory=SolveCount)
    log: list[dict] = dataclasses.field(default_factory=list)
    collapsed_to_sof: bool | None = None
    notes: list[str] = dataclasses.field(default_factory=list)
    start: dict | None = None
    extra: dict[str, Any] = dataclasses.field(default_factory=dict)
    convergence: dict | None = None

    stages: list = dataclasses.field(default_factory=list)

    def __post_init__(self):
        if not isinstance(self.solves, SolveCount):  # a plain number of SDPs (positional callers)
            self.solves = SolveCount(sdp=int(self.solves))
        self.status = Outcome(self.status)

    def __setattr__(self, name, value):
        if name == "status":  # one vocabulary: a status set later (adopt, judge) is an Outcome too
            value = Outcome(value)
        super().__setattr__(name, value)

    @property
    def record(self) -> DesignRecord:
        """The typed record of how this design was found (the ``start``, ``convergence`` and ``extra`` fields)."""
        return DesignRecord(StartRecord.of(self.start), Convergence.of(self.convergence), self.stages, self.extra)

    @property
    def outcome(self) -> Outcome:
        """The :class:`~jaxdelay.types.Outcome` (the same as ``status``)."""
        return self.status

    @property
    def message(self) -> str:
        """The outcome's message, with the first reason when there is one."""
        return self.status.message + (f" ({self.reasons[0]})" if self.reasons and not self.certified else "")

    @property
    def sdp_solves(self) -> int:
        """SDPs solved by the design (fallback solver calls not counted twice: see ``solves.calls``)."""
        return self.solves.sdp

    def to_dict(self) -> dict:
        """The JSON form (the CLI's ``--json``).

        Returns
        -------
        dict
            The fields (``status`` as its string, with ``status_class``, ``message``, ``sdp_solves``,
            ``solver_calls``; controller and certificate as their dicts; ``stages`` when any), and the keys
            of ``extra`` at the top level.
        """
        out = {k: getattr(self, k) for k in ("certified", "gamma", "h_max", "d", "iterations", "gamma_history", "status",
                                             "wall_time", "controller", "reasons", "method", "condition", "sdp_solves",
                                             "collapsed_to_sof", "notes", "start", "convergence")}
        out["status"] = self.status.value
        out["status_class"] = self.status.status.value
        out["message"] = self.message
        if self.stages:
            out["stages"] = self.stages
        out["controller"] = None if self.controller is None else self.controller.to_dict()
        out["solver_calls"] = self.solves.calls
        out["certificate"] = None if self.certificate is None else self.certificate.to_dict()
        out.update(self.extra)
        return out



def adopt(r, cert, gamma=None):
    """``r`` with ``cert`` (at the same h_max) as its outcome: certified, unless above the requested γ."""
    r.certified, r.gamma, r.certificate, r.controller, r.status, r.reasons = \
        True, cert.gamma, cert, cert.controller, "certified", []
    return judge(r, gamma)



def judge(r, gamma):
    """``r``, not certified when its γ is above the requested ``gamma`` (None: nothing requested)."""
    if gamma is not None and r.certified and r.gamma > gamma * (1 + 1e-9):
        r.certified, r.status = False, "not_certified"
        r.reasons = [f"best certified γ {r.gamma:.6g} is above the requested {gamma:.6g}"]
    return r
