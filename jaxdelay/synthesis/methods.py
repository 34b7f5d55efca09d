"""Design methods as objects, composed by small wrappers, and the public entry :func:`design`.

A method is a frozen object with a ``run(problem) -> DesignResult``; :func:`design` checks the problem and
runs the method. The methods:

- :class:`Descent` (the default): screened starts, a fixed-gain SDP certifying each, the monotone
  convex-overbounding descent, the end point re-analysed; under a condition other than the paper's it
  continues the paper-condition design with that condition's own descent; for a dynamic structure it
  runs two designs, the SOF-started one (the SOF design embedded exactly, so it is never worse than
  any static gain it found) and the dynamics-started one (the norm design, certified, then the
  descent), and returns the better certified result with both γ in its record
  (``Descent(dynamics=False)``: the SOF-started design only).
- :class:`Algorithm1`: the paper's iterative LMI algorithm from F₀ = 0 (Parlakci 2023, Algorithm 1).
- :class:`NormDesign`: dynamic structures only: what :class:`Descent` does for :class:`~jaxdelay.Dynamic` by
  default, asked for by name (an error for a static structure); for a structured dynamic controller (PI, PID,
  Masked, Decentralized with states) the norm design runs in θ of F̄(θ), beside the structured descent.

Wrappers (in the style of Optax's ``chain``) take a method and return one:

- :func:`multistart`: the method from several seeds, the best certified result;
- :func:`continue_in_h`: designs at smaller delay bounds first, each warm-starting the next;
- :func:`polish`: a fixed-gain analysis of the result's controller (P, Q, R, S re-optimised).

Each method refuses the options it would ignore: an error names the option instead of running a
different design than the one asked for.

Examples
--------
>>> import jaxdelay as jd
>>> problem = jd.Problem(jd.load_system("paper:2"), jd.Static(), jd.DelayBounds(h_max=0.5))
>>> method = jd.polish(jd.multistart(jd.Descent(max_iter=20), seeds=(0, 1)))
>>> result = jd.design(problem, method)          # doctest: +SKIP
>>> result.status, result.gamma                  # doctest: +SKIP
(<Outcome.CERTIFIED: 'certified'>, 1.93...)
"""
from __future__ import annotations

import dataclasses
import math
import time
from typing import Any, Callable

from .._defaults import DESIGN_MAX_H_RTOL
from ..errors import InputError
from ..lmi.analysis import analyze
from ..problem import DelayBounds, Problem
from ..structures import Dynamic, Static
from ..types import ControllerKind, SolveCount
from ._along_h import max_h_design
from ._design import run_design
from ._options import DesignOptions
from ._result import DesignResult, adopt


class Method:
    """What every design method is: ``run(problem)`` gives a :class:`DesignResult`.

    Subclasses are frozen dataclasses of their own options; :meth:`with_` returns a changed copy.
    """

    name = "method"

    def run(self, problem: Problem) -> DesignResult:  # pragma: no cover - the protocol
        """Design a controller for ``problem``.

        Parameters
        ----------
        problem : Problem

        Returns
        -------
        DesignResult

        Raises
        ------
        NotImplementedError
            In this base class: every method implements it.
        """
        raise NotImplementedError

    def with_(self, **changes) -> "Method":
        """A copy with some options changed, validated again.

        Parameters
        ----------
        **changes
            New values of the method's options (its dataclass fields).

        Returns
        -------
        Method

        Raises
        ------
        InputError
            A name the method does not have (that field), or a value its validation refuses.
        """
        bad = [k for k in changes if k not in {f.name for f in dataclasses.fields(self)}]
        if bad:
            raise InputError(f"{type(self).__name__} has no option {bad[0]!r}", field=bad[0])
        return dataclasses.replace(self, **changes)


@dataclasses.dataclass(frozen=True)
class Descent(Method):
    """The default method: screened starts and the monotone convex-overbounding descent, for every condition.

    Parameters
    ----------
    max_iter : int or None
        Descent iterations in all (default 60; a dynamic structure gives half to its SOF stage).
    starts : int
        Certified starts probed before the best one is continued.
    seed : int
        Seed of the random screen of starting gains.
    explore : bool
        False descends from a certifying warm start only (no screen, no continuation).
    gain_bound, gain_bound_kind : float or None, str
        Optional F̄'F̄ < αI (``"spectral"``) or trace(F̄'F̄) < α (``"trace"``).
    decay : float or None
        Decay rate σ ≥ 0 used during the design (eq. 29's shift); the certificate is of the unshifted LMI.
    warm_start : DesignResult, Certificate or None
        A previous result whose controller is tried first.
    progress : callable or None
        Receives dicts ``iteration, gamma, lambda, phase``.
    dynamics : bool or None
        Dynamic structures: also run the dynamics-started design (None, the default: yes for
        :class:`~jaxdelay.Dynamic`, no for a structure with fixed entries; False: the SOF-started design only,
        the behaviour before issue 29; True for a structured dynamic controller: the norm design in θ beside its
        descent; True for a static structure is an error).
    """

    max_iter: int | None = None
    starts: int = 3
    seed: int = 0
    explore: bool = True
    gain_bound: float | None = None
    gain_bound_kind: str = "spectral"
    decay: float | None = None
    warm_start: Any = None
    progress: Callable | None = None
    dynamics: bool | None = None
    name = "default"

    def __post_init__(self):
        self.options()  # validated once, at construction

    def options(self, **more) -> DesignOptions:
        """The search options of this method, as the design engine takes them.

        Parameters
        ----------
        **more
            Further :class:`DesignOptions` fields (``dynamics=True`` for :class:`NormDesign`).

        Returns
        -------
        DesignOptions
            With ``method="default"``.

        Raises
        ------
        InputError
            An option out of range (the field is named).
        """
        more.setdefault("dynamics", self.dynamics)
        return DesignOptions(method="default", max_iter=self.max_iter, gain_bound=self.gain_bound,
                             gain_bound_kind=self.gain_bound_kind, decay=self.decay, progress=self.progress,
                             warm_start=self.warm_start, seed=self.seed, starts=self.starts, explore=self.explore,
                             **more)

    def run(self, problem: Problem) -> DesignResult:
        """Design for ``problem`` with this method's options.

        Parameters
        ----------
        problem : Problem

        Returns
        -------
        DesignResult
            Certified only when the exact verifier accepted its certificate.

        Raises
        ------
        InputError
            A structure with fixed entries under a non-paper condition (field ``structure``: the descent in θ
            of F̄(θ) runs under the paper's conditions), or a warm start outside the structure (field ``warm_start``).
        """
        return run_design(problem, self.options())


@dataclasses.dataclass(frozen=True)
class NormDesign(Method):
    """Dynamic structures: the dynamics-started design beside the SOF-started descent; the better wins.

    The same design :class:`Descent` runs for a dynamic structure by default, asked for by name (a
    static structure is refused, and ``descent.dynamics=False`` is overridden). For a structure with fixed
    entries (PI, PID, Masked with n_c > 0, Decentralized with states) the structured descent runs first and the
    norm design minimises over θ of F̄(θ) from its controller; the norm-optimal controller is certified in its
    own coordinates (it stays of the structure), then the descent in θ continues from it.

    The fixed-order controller minimising the largest constant-delay H∞ norm over the vertices
    (:func:`jaxdelay.norm_design`, started from the SOF design's gain among others) is certified by a
    balanced fixed-controller SDP (continued in h_max where it does not certify at h_max), then the
    descent runs from that certificate. Both γ are reported in the result's record.

    Parameters
    ----------
    descent : Descent
        The options of both descents (SOF-started and dynamics-started).
    """

    descent: Descent = dataclasses.field(default_factory=Descent)
    name = "norm design"

    def __post_init__(self):
        if not isinstance(self.descent, Descent):
            raise InputError(f"NormDesign(descent=...) takes a Descent, got {type(self.descent).__name__}",
                             field="descent")

    def run(self, problem: Problem) -> DesignResult:
        """Design a dynamic controller for ``problem`` (both starts; the better result).

        Parameters
        ----------
        problem : Problem
            With a :class:`~jaxdelay.Dynamic` structure.

        Returns
        -------
        DesignResult
            Certified only when the exact verifier accepted its certificate.

        Raises
        ------
        InputError
            A static structure (field ``structure``); a structure with fixed entries under a non-paper condition
            (field ``structure``).
        """
        if not problem.is_dof:
            raise InputError("NormDesign designs dynamic controllers: use the structure Dynamic(nc)", field="structure")
        return run_design(problem, self.descent.options(dynamics=True))


@dataclasses.dataclass(frozen=True)
class Algorithm1(Method):
    """The paper's iterative LMI algorithm (Parlakci 2023, Algorithm 1) from F₀ = 0, with bisection on γ
    when the problem has no target.

    Parameters
    ----------
    max_iter : int or None
        k_max of each run (default 3000).
    gain_bound, gain_bound_kind : float or None, str
        The gain bound α of eq. (30) and its kind.
    decay : float or None
        The decay-rate shift σ of eq. (29).
    progress : callable or None
        Receives one dict per iteration.
    """

    max_iter: int | None = None
    gain_bound: float | None = None
    gain_bound_kind: str = "spectral"
    decay: float | None = None
    progress: Callable | None = None
    name = "paper"

    def __post_init__(self):
        self.options()

    def options(self) -> DesignOptions:
        """The search options of this method, as the design engine takes them.

        Returns
        -------
        DesignOptions
            With ``method="paper"``.

        Raises
        ------
        InputError
            An option out of range (the field is named).
        """
        return DesignOptions(method="paper", max_iter=self.max_iter, gain_bound=self.gain_bound,
                             gain_bound_kind=self.gain_bound_kind, decay=self.decay, progress=self.progress)

    def run(self, problem: Problem) -> DesignResult:
        """Run Algorithm 1 on ``problem``.

        Parameters
        ----------
        problem : Problem
            Under one of the paper's conditions (Theorem 1/2, Corollary 1/2).

        Returns
        -------
        DesignResult
            Certified only when the exact verifier accepted its certificate.

        Raises
        ------
        InputError
            Another condition (field ``condition``); a structure with fixed entries (field ``structure``).
        """
        if not problem.is_paper_condition:
            raise InputError(f"Algorithm1 is written for the paper's conditions, not {problem.condition.name}; "
                             "use Descent() under other conditions", field="condition")
        return run_design(problem, self.options())


# -- wrappers ----------------------------------------------------------------------------------

def _better(a: DesignResult | None, b: DesignResult) -> DesignResult:
    """The better of two results: certified beats not, then the smaller γ."""
    if a is None:
        return b
    ka = (0, a.gamma) if a.certified else (1, math.inf)
    kb = (0, b.gamma) if b.certified else (1, math.inf)
    return b if kb < ka else a


def _fields_of(method: Method, *names: str) -> None:
    have = {f.name for f in dataclasses.fields(method)} if dataclasses.is_dataclass(method) else set()
    for n in names:
        if n not in have:
            raise InputError(f"{type(method).__name__} has no {n!r} option, which this wrapper needs", field=n)


@dataclasses.dataclass(frozen=True)
class _MultiStart(Method):
    inner: Method
    seeds: tuple
    name = "multistart"

    def run(self, problem: Problem) -> DesignResult:
        best, count, tried, t0 = None, SolveCount(), [], time.perf_counter()
        for seed in self.seeds:
            r = _seeded(self.inner, int(seed)).run(problem)
            count += r.solves
            tried.append({"seed": int(seed), "certified": r.certified, "gamma": r.gamma})
            best = _better(best, r)
        best.solves, best.wall_time = count, time.perf_counter() - t0
        best.stages.append({"wrapper": "multistart", "runs": tried})
        return best


def _seeded(method: Method, seed: int) -> Method:
    """``method`` with its start screen's seed set (a NormDesign's is its descent's)."""
    if isinstance(method, NormDesign):
        return NormDesign(method.descent.with_(seed=seed))
    return method.with_(seed=seed)


def multistart(method: Method, seeds=None, *, starts: int | None = None) -> Method:
    """``method`` run once per seed of its random start screen; the best certified result (its ``stages``
    list every run).

    Parameters
    ----------
    method : Method
        A method with a ``seed`` option (:class:`Descent`, or :class:`NormDesign` through its descent).
    seeds : sequence of int, optional
        The seeds, one run each (default ``range(starts)``, ``starts`` default 3).
    starts : int, optional
        The number of runs, when ``seeds`` is not given.

    Returns
    -------
    Method

    Raises
    ------
    InputError
        A method without a ``seed`` option, no seed, or both ``seeds`` and ``starts``.
    """
    if seeds is not None and starts is not None:
        raise InputError("give seeds or starts, not both", field="starts")
    if seeds is None:
        if starts is not None and (isinstance(starts, bool) or int(starts) != starts or starts < 1):
            raise InputError(f"starts must be an integer >= 1, got {starts!r}", field="starts")
        seeds = tuple(range(3 if starts is None else int(starts)))
    if not isinstance(method, NormDesign):
        _fields_of(method, "seed")
    if not seeds:
        raise InputError("multistart needs at least one seed", field="seeds")
    return _MultiStart(method, tuple(seeds))


@dataclasses.dataclass(frozen=True)
class _ContinueInH(Method):
    inner: Method
    fractions: tuple
    name = "continue_in_h"

    def run(self, problem: Problem) -> DesignResult:
        count, steps, warm, t0 = SolveCount(), [], None, time.perf_counter()
        for f in self.fractions:
            r = self.inner.with_(warm_start=warm).run(problem.replace(h_max=problem.h_max * f, gamma=None))
            count += r.solves
            steps.append({"h_max": problem.h_max * f, "certified": r.certified, "gamma": r.gamma})
            if r.certified:
                warm = r
        final = self.inner.with_(warm_start=warm).run(problem)
        count += final.solves
        final.solves, final.wall_time = count, time.perf_counter() - t0
        final.stages.append({"wrapper": "continue_in_h", "steps": steps})
        return final


def continue_in_h(method: Method, fractions=(0.5, 0.75)) -> Method:
    """``method`` at the delay bounds ``fraction × h_max`` in increasing order, each certified result the
    warm start of the next, then at h_max itself (warm-started from the last certified one). A certificate
    at a smaller h_max proves nothing at h_max; its controller is only a start.

    Parameters
    ----------
    method : Method
        A method with a ``warm_start`` option (:class:`Descent`).
    fractions : sequence of float
        Fractions of h_max in (0, 1), increasing.

    Returns
    -------
    Method
        Its result is the design at h_max, with the steps listed in ``stages``.

    Raises
    ------
    InputError
        A method without a ``warm_start`` option (field ``warm_start``); fractions not increasing within
        (0, 1) (field ``fractions``).
    """
    _fields_of(method, "warm_start")
    fr = tuple(float(f) for f in fractions)
    if any(not (0 < f < 1) for f in fr) or list(fr) != sorted(fr):
        raise InputError(f"fractions must increase within (0, 1), got {fractions!r}", field="fractions")
    return _ContinueInH(method, fr)


@dataclasses.dataclass(frozen=True)
class _Polish(Method):
    inner: Method
    name = "polish"

    def run(self, problem: Problem) -> DesignResult:
        r = self.inner.run(problem)
        if r.certificate is None:
            return r
        a = analyze(problem.system, r.certificate.controller, problem.h_max, problem.d, condition=problem.condition,
                    d_min=problem.d_min)
        r.stages.append({"wrapper": "polish", "gamma": a.gamma, "certified": a.certified})
        if a.certified and (not r.certified or a.gamma < r.gamma) and \
                (problem.gamma is None or a.gamma <= problem.gamma * (1 + 1e-9)):
            adopt(r, a.certificate, problem.gamma)
        return r


def polish(method: Method) -> Method:
    """``method``, then a fixed-gain analysis of its controller under the problem's condition (every LK
    matrix re-optimised, γ minimised); its certificate replaces the method's when it certifies a smaller γ.

    Parameters
    ----------
    method : Method

    Returns
    -------
    Method
        Its result records the analysis in ``stages``; an analysed γ above the problem's target γ is not
        adopted.

    Raises
    ------
    InputError
        ``method`` is not a method object (field ``method``).
    """
    if not isinstance(method, Method):
        raise InputError(f"polish takes a method, got {method!r}", field="method")
    return _Polish(method)


# -- the public entry --------------------------------------------------------------------------

def design(problem, *args, method: Method | None = None, **legacy) -> DesignResult:
    """Design a controller for ``problem`` with ``method`` (default :class:`Descent`).

    Parameters
    ----------
    problem : Problem
        What to design (plant, structure, delay bounds, condition, optional target γ).
    method : Method, optional
        :class:`Descent` (default), :class:`Algorithm1`, :class:`NormDesign`, or a wrapped method
        (:func:`multistart`, :func:`continue_in_h`, :func:`polish`).

    Returns
    -------
    DesignResult
        ``status`` is an :class:`~jaxdelay.types.Outcome` (``status.status`` the four-valued
        :class:`~jaxdelay.types.Status`); ``certified`` only when the certificate passed the exact
        verifier (:func:`jaxdelay.verify`), and then γ bounds the L2 gain for every delay the problem's
        :class:`~jaxdelay.DelayBounds` allow.

    Raises
    ------
    InputError
        A method option the problem cannot use (e.g. :class:`Algorithm1` under another condition).

    Notes
    -----
    The older keyword form ``design(system, h_max, d=None, controller="sof", nc=None, gamma=None,
    condition=None, d_min=None, method="default", max_iter=..., dynamics=None, ...)`` still works: it
    builds the Problem and the method and calls this function.
    """
    if not isinstance(problem, Problem):
        problem, method = problem_from_keywords(problem, *args, method=method, **legacy)
    elif args or legacy:
        raise InputError("design(problem, method=...) takes the problem and a method; its options go in the method",
                         field=next(iter(legacy), "method"))
    if method is None:
        method = Descent()
    if not isinstance(method, Method):
        raise InputError(f"method must be a method object (Descent(), Algorithm1(), NormDesign()), got {method!r}",
                         field="method")
    return method.run(problem)


def design_max_h(problem, *args, method: Method | None = None, h_start: float | None = None,
                 rtol: float = DESIGN_MAX_H_RTOL,
                 h_cap: float = 100.0, progress=None, **legacy) -> DesignResult:
    """The largest h_max at which ``method`` finds a controller with certified γ ≤ ``problem.gamma``.

    Parameters
    ----------
    problem : Problem
        Its ``gamma`` is the target (required); its h_max is where the bracketing starts unless
        ``h_start`` is given.
    method : Descent or Algorithm1, optional
        The design run at each h_max (default :class:`Descent`).
    h_start, rtol, h_cap : float
        First h_max tried, relative width of the final bracket, largest h_max tried.
    progress : callable, optional
        Receives one entry per design.

    Returns
    -------
    DesignResult
        The design at the largest certified h_max; ``extra["h_history"]`` (``record.details``) lists every design.

    Raises
    ------
    InputError
        A method other than :class:`Descent` or :class:`Algorithm1` (field ``method``), a problem without
        a target γ (field ``gamma``).

    Notes
    -----
    The older form ``design_max_h(system, gamma, d=None, **design keywords)`` still works.
    """
    if not isinstance(problem, Problem):
        system, gamma = problem, (args[0] if args else legacy.pop("gamma"))
        d = args[1] if len(args) > 1 else legacy.pop("d", None)
        legacy.setdefault("h_max", h_start or 0.5)
        problem, method = problem_from_keywords(system, d=d, gamma=gamma, method=method, **legacy)
    method = Descent() if method is None else method
    if not isinstance(method, (Descent, Algorithm1)):
        raise InputError("design_max_h runs Descent or Algorithm1 at each h_max", field="method")
    return max_h_design(problem, method.options(), h_start=h_start, rtol=rtol, h_cap=h_cap, progress=progress)


_LEGACY_METHOD_KEYS = {"max_iter", "gain_bound", "gain_bound_kind", "decay", "progress", "warm_start", "seed", "starts",
                       "explore", "dynamics", "options"}


def problem_from_keywords(system, h_max=None, d=None, *, controller="sof", nc=None, gamma=None, condition=None,
                          d_min=None, method=None, structure=None, **kw) -> tuple[Problem, Method]:
    """(Problem, method object) of the older keyword form of :func:`design` (see its Notes); ``structure``, a
    :class:`~jaxdelay.structures.ControllerStructure`, replaces ``controller``/``nc`` (it names its kind)."""
    bad = [k for k in kw if k not in _LEGACY_METHOD_KEYS]
    if bad:
        raise InputError(f"design() got an unexpected option {bad[0]!r}", field=bad[0])
    if h_max is None:
        raise InputError("design needs h_max (or a Problem)", field="h_max")
    kind = ControllerKind.parse(controller)
    if structure is not None:
        if nc is not None:
            raise InputError("nc goes with controller='dof'; a structure names its own order", field="nc")
        kind = structure.kind
    elif kind.is_dof:
        structure = Dynamic(system.n if nc is None else nc)
    else:
        if nc is not None:
            raise InputError("nc (the controller order) is for controller='dof'", field="nc")
        structure = Static()
    problem = Problem(system, structure, DelayBounds(h_max, d, d_min), condition=condition, gamma=gamma)
    if isinstance(method, Method):
        if kw:
            raise InputError(f"{next(iter(kw))} goes into the method object", field=next(iter(kw)))
        return problem, method
    opts = DesignOptions.from_keywords(kw.pop("options", None), method=method or "default", **kw)
    return problem, method_from_options(opts.check_for(kind.is_dof))


def method_from_options(opts: DesignOptions) -> Method:
    """The method object a :class:`DesignOptions` names."""
    if opts.method == "paper":
        return Algorithm1(opts.max_iter, opts.gain_bound, opts.gain_bound_kind, opts.decay, opts.progress)
    descent = Descent(opts.max_iter, opts.starts, opts.seed, opts.explore, opts.gain_bound, opts.gain_bound_kind,
                      opts.decay, opts.warm_start, opts.progress, opts.dynamics)
    return NormDesign(descent) if opts.dynamics is True else descent
