"""The outcome of a design: the verified certificate and the record of how it was found."""
from __future__ import annotations

import dataclasses
from typing import Any

from ..certificate import Certificate
from ..types import SolveCount


@dataclasses.dataclass
class DesignResult:
    """Result of :func:`jaxdelay.synthesis.design` / :func:`design_max_h`.

    ``certified`` is True only when ``certificate`` passed :func:`jaxdelay.verify`; ``gamma`` and
    ``h_max`` are then the certificate's (γ is an upper bound on the L2 gain for every delay
    0 < h(t) ≤ h_max, with ḣ ≤ d for Theorem 1/2). ``gamma_history`` is the γ of every accepted
    descent iteration (non-increasing for the default method); ``log`` has one dict per iteration
    (for ``method="paper"``: k, λ_k, the step statuses). ``status`` is one of ``certified``,
    ``not_certified``, ``infeasible_start``, ``max_iter``, ``error``. ``convergence`` (default
    method) says what stopped the descent: ``stop`` (``converged``, ``budget``, ``target``,
    ``rejected``), the relative γ change over the last window and of the last step, the γ of the
    last fixed-gain analysis, and ``text`` (e.g. "stopped at budget (60 iterations), still
    improving by 0.4 % over the last 5 iterations"). ``solves`` counts every SDP the design solved
    (and its solver calls); ``sdp_solves`` (the JSON key) is its SDP count.

    ``extra`` holds what only some designs record; :meth:`to_dict` (the CLI's ``--json``) puts its
    keys at the top level:

    - DOF, default method (when it ran its SOF stage): ``sof_gamma`` and ``sof_iterations`` (the SOF design the DOF one started
      from; ``iterations`` includes them), ``sof_started_gamma`` (γ of the design started from it);
      with ``dynamics``: ``dynamics_started_gamma`` and ``norm_design`` (the norm design's lower
      bound, start, stability, evaluations and time).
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

    def __post_init__(self):
        if not isinstance(self.solves, SolveCount):  # a plain number of SDPs (positional callers)
            self.solves = SolveCount(sdp=int(self.solves))

    @property
    def sdp_solves(self) -> int:
        """SDPs solved by the design (fallback solver calls not counted twice: see ``solves.calls``)."""
        return self.solves.sdp

    def to_dict(self) -> dict:
        out = {k: getattr(self, k) for k in ("certified", "gamma", "h_max", "d", "iterations", "gamma_history", "status",
                                             "wall_time", "controller", "reasons", "method", "condition", "sdp_solves",
                                             "collapsed_to_sof", "notes", "start", "convergence")}
        out["solver_calls"] = self.solves.calls
        out["certificate"] = None if self.certificate is None else self.certificate.to_dict()
        out.update(self.extra)
        return out
