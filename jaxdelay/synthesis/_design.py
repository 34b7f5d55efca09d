"""run_design: the engine under every method object (Parlakci 2023, Theorems 1–2, Corollaries 1–2).

One :class:`~jaxdelay.Problem` and one :class:`DesignOptions` in, one :class:`DesignResult` out, by the
route the problem and the options name:

- a condition other than the paper's: the descent under that condition (:mod:`._condition_descent`),
  started from the paper-condition design, which this function runs for it;
- ``options.method == "paper"``: Algorithm 1 (:mod:`._paper`);
- otherwise the default method: SOF (:mod:`._sof`) or DOF (:mod:`._dof`, started from the SOF design
  embedded exactly, so it is never worse).

Users call :func:`jaxdelay.design` with a method object (:mod:`jaxdelay.synthesis.methods`); nothing in
the package calls the public entry.
"""
from __future__ import annotations

import time

from .._system import augment
from ..certificate import Certificate
from ..errors import InputError
from ..problem import Problem
from ..types import SolveCount
from ._condition_descent import design_under_condition
from ._dof import _design_dof, _structured_dynamics_started
from ._monotone_h import no_worse_than_warm_start
from ._options import DesignOptions
from ._paper import design_paper
from ._result import DesignResult
from ._sof import _design_sof, _design_sof_h
from ._warm import _warm_gain


def run_design(problem: Problem, opts: DesignOptions) -> DesignResult:
    """Design for ``problem`` with the search options ``opts`` (checked against the structure).

    The result is never worse than the warm start's controller analysed at this delay class when the
    warm start is a certificate for a larger one (:func:`._monotone_h.no_worse_than_warm_start`)."""
    opts = opts.check_for(problem.is_dof)
    _check_memory(problem)
    structured = not problem.structure.unstructured
    if structured:
        opts = _structured_options(problem, opts)
    r = _route(problem, opts)
    nc = problem.structure.nc if problem.is_dof else None
    r = no_worse_than_warm_start(problem.system, r, problem.h_max, problem.d, problem.gamma, problem.structure.kind,
                                 nc, opts, problem.d_min)
    return _stamp_structure(problem, r) if structured else r


def _check_memory(problem: Problem) -> None:
    """Refuse up front a design whose SDPs' solver memory would exceed the budget (``JAXDELAY_SDP_MEMORY_GB``):
    the descent's step is the fixed-gain SDP of the problem's condition with the gain's entries as unknowns and,
    in each negative block, the rows of the step's Schur complement (2 m, 4 m with a delayed input)."""
    from ..lmi import check_sdp_memory

    plant = augment(problem.system, int(problem.structure.nc)) if problem.is_dof else problem.system
    k = plant.m * (2 if getattr(plant.vertex(0), "Buh", None) is not None else 1)
    check_sdp_memory(plant, problem.condition, problem.h_max, problem.d, "design step", extra_unknowns=plant.m * plant.p,
                     extra_order=2 * k)


def _structured_options(problem: Problem, opts: DesignOptions) -> DesignOptions:
    """The options of a design in θ of F̄(θ) (the structure carried to every descent step and start draw),
    after refusing what would optimise entries the structure fixes."""
    st = problem.structure
    if not problem.is_paper_condition:
        raise InputError(f"{st!r}: a structured design runs under the paper's conditions (the descent in θ); "
                         f"design with condition=None, then analyse the gain under {problem.condition.name}",
                         field="structure")
    if opts.method == "paper":
        raise InputError(f"{st!r}: Algorithm 1 optimises every entry of F̄; use the default method (descent in θ)",
                         field="structure")
    cert = getattr(opts.warm_start, "certificate", opts.warm_start)
    if isinstance(cert, Certificate):
        why = st.violation_of(cert.controller)
        if why:
            raise InputError(f"the warm start is not of the structure {st!r}: {why}", field="warm_start")
    # a structure's dynamics-started design (the norm design in θ) runs when asked for (NormDesign, dynamics=True)
    return opts.with_(structure=st, dynamics=opts.dynamics is True)


def _stamp_structure(problem: Problem, r: DesignResult) -> DesignResult:
    """Store the structure in the result's certificate (the loader and the verifier check it); a result whose
    controller left its structure is reported as not certified (it cannot happen by construction: each step's
    gain is F̄(θ))."""
    st = problem.structure
    if r.certificate is None:
        return r
    r.certificate.extra["structure"] = st.to_dict()
    why = st.violation_of(r.certificate.controller)
    if why:
        r.certified, r.status = False, "not_certified"
        r.reasons = [f"the design left its structure {st!r}: {why}"]
    return r


def _route(problem: Problem, opts: DesignOptions) -> DesignResult:
    """The route the problem and the options name (see the module docstring)."""
    system, h_max, d, gamma = problem.system, problem.h_max, problem.d, problem.gamma
    nc = problem.structure.nc if problem.is_dof else None
    kind = problem.structure.kind
    notes = list(problem.notes)
    if not problem.is_paper_condition:
        return design_under_condition(system, h_max, d, problem.condition, controller=kind, nc=nc, gamma=gamma,
                                      options=opts, notes=notes, paper_design=_paper_condition_design)
    if opts.method == "paper":
        r = design_paper(system, h_max, d, controller=kind, nc=nc, gamma=gamma, options=opts)
        r.notes = notes + r.notes
        return r
    t0 = time.perf_counter()
    count = SolveCount()  # every SDP of this design, whichever stage ran it
    if problem.is_dof and opts.structure is not None:
        # structured DOF (PI, PID, masked, decentralized): the descent in θ on the augmented plant from structured
        # screened starts (the SOF embedding is not of the structure); asked for, the norm design in θ beside it
        plant = augment(system, int(nc))
        r = _design_sof(system, plant, True, h_max, d, gamma, opts, count,
                        warm_F=_warm_gain(opts.warm_start, True, int(nc)))
        if opts.dynamics is True and opts.explore and (gamma is None or not (r.certified and r.gamma <= gamma)):
            r = _structured_dynamics_started(system, plant, r, h_max, d, int(nc), gamma, opts, count)
    elif problem.is_dof:
        r = _design_dof(system, h_max, d, int(nc), gamma, opts, count)
    else:
        r = _design_sof_h(system, h_max, d, gamma, opts, count, _warm_gain(opts.warm_start, False, None))
    r.notes = notes + r.notes
    r.wall_time = time.perf_counter() - t0
    return r


def _paper_condition_design(problem: Problem, opts: DesignOptions) -> DesignResult:
    """The paper-condition design a descent under another condition starts from (same structure and delays)."""
    return run_design(problem.replace(condition=None, gamma=None), opts)
