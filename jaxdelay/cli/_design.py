"""``jaxdelay design SYSTEM --hmax H``: H∞ SOF / DOF synthesis (minimise γ, reach γ, or largest h_max)."""
from __future__ import annotations

import click

from ._common import check_writable, emit_json, finite_float, nonneg_float, positive_float, write_out


def _progress(enabled: bool):
    if not enabled:
        return None

    def cb(e):
        lam = "" if e.get("lambda") is None else f"  λ = {e['lambda']:.6g}"
        g = "" if e.get("gamma") is None else f"  γ = {e['gamma']:.6g}"
        click.echo(f"  [{e.get('phase', '')}] iteration {e.get('iteration')}{g}{lam}", err=True)
    return cb


@click.command("design")
@click.argument("system")
@click.option("--hmax", "h_max", type=float, default=None, callback=positive_float("--hmax"),
              help="Delay bound h_max > 0 (with --largest-hmax: a starting bracket, optional).")
@click.option("--d", "d", type=float, default=None, callback=nonneg_float("--d"),
              help="Delay-rate bound ḣ ≤ d: Theorem 1 (2 for DOF). Absent: Corollary 1 (2), any delay rate.")
@click.option("--dmin", "d_min", type=float, default=None, callback=finite_float("--dmin"), help="Lower delay-rate bound d_min ≤ ḣ (two-sided, with --d; needs --condition wirtinger, bessel-legendre-N or free-matrix, whose two-sided form splits the integral state at t−h(t) and checks the corners ḣ ∈ {d_min, d}). Absent: ḣ unbounded below (the paper's setting). A negative value: --dmin=-0.5 or --dmin -0.5.")
@click.option("--controller", type=click.Choice(["sof", "dof"]), default="sof", show_default=True, help="Static or dynamic output feedback.")
@click.option("--nc", type=int, default=None, help="DOF controller order (default: the plant order n).")
@click.option("--structure", "structure", default=None, metavar="FILE",
              help="A controller structure file (TOML or JSON, docs/formats.md): masked, decentralized, pi, pid, ... "
                   "The descent then moves only its free parameters θ of F̄(θ); it names the controller kind and "
                   "order (no --controller dof / --nc), and the certificate stores it.")
@click.option("--gamma", type=float, default=None, callback=positive_float("--gamma"),
              help="Look for any controller with certified γ ≤ GAMMA (default: minimise γ).")
@click.option("--largest-hmax", is_flag=True, help="With --gamma: the largest h_max at which γ ≤ GAMMA is certified.")
@click.option("--method", type=click.Choice(["default", "paper"]), default="default", show_default=True,
              help="default: screened starts + monotone convex-overbounding descent; paper: the paper's Algorithm 1.")
@click.option("--max-iter", type=int, default=None, help="Iteration limit (default: 60 descent iterations in all for --method default, a DOF design giving half to its SOF stage; 12 for the descent under a non-paper --condition; Algorithm 1: k_max = 3000).")
@click.option("--gain-bound", type=float, default=None, callback=positive_float("--gain-bound"), help="Bound α on the gain.")
@click.option("--gain-bound-kind", type=click.Choice(["spectral", "trace"]), default="spectral", show_default=True,
              help="spectral: F'F < αI; trace: trace(F'F) < α (the paper's eq. 28).")
@click.option("--decay", type=float, default=None, callback=nonneg_float("--decay"), help="Decay-rate shift σ ≥ 0 (eq. 29).")
@click.option("--condition", default=None, metavar="NAME",
              help="Certify under this LMI condition: the paper's (default), wirtinger, bessel-legendre-N or free-matrix (warm start from the paper's design, then descent).")
@click.option("--objective", type=click.Choice(["certified", "norm"]), default="certified", show_default=True,
              help="certified: minimise the certified γ; norm: minimise the largest constant-delay H∞ norm over the "
                   "vertices and delays in [0, h_max] (a lower bound on any certificate's γ; the controller is NOT "
                   "certified; exit 0 when every frozen loop is stable).")
@click.option("--dynamics/--no-dynamics", default=None,
              help="DOF: the dynamics-started design (a controller of order nc minimising the small-gain norm of "
                   "the time-varying delay, or the constant-delay norms where that test proves nothing or a rate "
                   "bound d < 1 is given; certified, then the descent) runs beside the SOF-started design by default and the better certified result is kept, both γ "
                   "reported; --dynamics is that default by name, --no-dynamics the SOF-started design only. With --structure "
                   "(PI, PID, masked, decentralized with states) it runs in θ of F̄(θ) when asked for (--dynamics).")
@click.option("--warm-start", "warm_start", default=None, metavar="CERT",
              help="A certificate file whose controller starts the design. One certified for a larger delay class "
                   "(its h_max ≥ --hmax, its d ≥ --d or any rate) also bounds the result: the design never ends above "
                   "what that controller certifies at --hmax.")
@click.option("--out", "out", default=None, help="Write the verified certificate (JSON) here (atomically).")
@click.option("--quiet", is_flag=True, help="No progress lines on stderr.")
@click.option("--no-sim-bound", is_flag=True, help="Skip the simulated-gain lower bound (the constant-delay H∞ norms are always reported).")
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object (keys certified, gamma, iterations, controller, lower_bounds, ...).")
def command(system, h_max, d, controller, nc, gamma, largest_hmax, method, max_iter, gain_bound, gain_bound_kind, decay, condition,
            objective, dynamics, out, quiet, as_json, no_sim_bound=False, d_min=None, warm_start=None, structure=None):
    """Design an H∞ output-feedback controller for SYSTEM (Parlakci 2023, Theorems 1–2, Corollaries 1–2).

    Without --gamma it minimises the certified γ at (h_max, d); with --gamma it stops at the first
    controller reaching it; with --gamma --largest-hmax it finds the largest h_max certified at γ.
    Every reported certificate passed the independent exact verifier. Progress (iteration, γ, λ)
    goes to stderr. Exit 0 when certified, 1 when not.
    """
    from .._system import load_system

    out_p = check_writable(out)
    sys_ = load_system(system)
    st = None
    if structure is not None:
        st, controller, nc = _structure(sys_, structure, controller, nc, max_iter)
    else:
        nc = _order(sys_, controller, nc, max_iter)
    if objective == "norm":
        return _norm_command(sys_, h_max, controller, nc, out, as_json, st)
    warm = {} if warm_start is None else {"warm_start": _warm_start(sys_, system, warm_start, largest_hmax, method)}
    kw = _problem(controller, nc, d, condition, dynamics, d_min=d_min, method=method, max_iter=max_iter, gain_bound=gain_bound,
                  gain_bound_kind=gain_bound_kind, decay=decay, progress=_progress(not quiet), **warm)
    if st is not None:
        kw.update(structure=st, nc=None)
    if condition is not None:  # an order too large for this machine is refused before the paper's start design
        from ..lmi import check_sdp_size
        from .._system import augment
        from ..lmi.conditions import get_condition

        cond = get_condition(condition, dof=controller == "dof", d=d, d_min=d_min)
        check_sdp_size(augment(sys_, nc) if controller == "dof" else sys_, cond, h_max, d, field="--condition")
    r = _run(sys_, h_max, d, gamma, largest_hmax, kw)
    payload = r.to_dict()
    text = _certified_text(r, sys_, payload, no_sim_bound) if r.certified else (
        f"NOT CERTIFIED ({r.status}, {r.iterations} iterations, {r.wall_time:.1f} s)"
        + "".join(f"\n  reason: {x}" for x in r.reasons))
    text += _record_text(r, nc)
    text += write_out(r.certificate if r.certified else None, out_p, payload)
    if as_json:
        payload["log"] = r.log
        emit_json(payload)
    else:
        click.echo(text)
    return 0 if r.certified else 1


def _warm_start(sys_, system, path, largest_hmax, method):
    """The certificate of ``--warm-start``, checked against SYSTEM."""
    from .._limits import check_same_system
    from ..certificate import load_certificate
    from ..errors import InputError

    if largest_hmax or method != "default":
        raise InputError("--warm-start goes with a default-method design at --hmax", field="--warm-start")
    cert = load_certificate(path)
    check_same_system(sys_, cert, system, path)
    return cert


def _structure(sys_, path, controller, nc, max_iter):
    """(structure, controller kind, order) of ``--structure FILE``, checked against SYSTEM and the other flags."""
    from ..errors import InputError
    from ..structures import load_structure

    if nc is not None or controller != "sof":
        raise InputError("the structure file names the controller kind and order: drop --controller / --nc",
                         field="--structure")
    if max_iter is not None and max_iter < 1:
        raise InputError(f"must be >= 1, got {max_iter}", field="--max-iter")
    st = load_structure(path)
    try:
        bound = st.bind(sys_)
    except InputError as e:
        raise InputError(e.message, path, e.field or "structure") from None
    return st, bound.kind.value, (bound.nc if bound.kind.is_dof else None)


def _order(sys_, controller, nc, max_iter):
    """The DOF order (default: the plant order n; refused for SOF), with ``--max-iter`` checked."""
    from ..errors import InputError

    if controller == "dof":
        nc = sys_.n if nc is None else nc
        if nc < 1:
            raise InputError(f"must be an integer >= 1, got {nc}", field="--nc")
    elif nc is not None:
        raise InputError("--nc is only for --controller dof", field="--nc")
    if max_iter is not None and max_iter < 1:
        raise InputError(f"must be >= 1, got {max_iter}", field="--max-iter")
    return nc


def _problem(controller, nc, d, condition, dynamics, d_min=None, **options) -> dict:
    """The keywords of ``design`` / ``design_max_h`` besides (h_max, d, γ): controller, order, the
    :class:`DesignOptions` and the condition (checked here, so a bad name fails before any solve)."""
    from ..errors import InputError
    from ..synthesis import DesignOptions

    if dynamics is not None and controller != "dof":
        raise InputError("--dynamics / --no-dynamics is for --controller dof", field="--dynamics")
    kw = dict(controller=controller, nc=nc, options=DesignOptions(dynamics=dynamics, **options))
    if condition is not None or d_min is not None:
        from ..lmi.conditions import get_condition
        get_condition(condition, dof=controller == "dof", d=d, field="--condition", d_min=d_min, d_min_field="--dmin")
        kw["condition"] = condition
    if d_min is not None:
        kw["d_min"] = d_min
    return kw


def _run(sys_, h_max, d, gamma, largest_hmax, kw):
    """The design at h_max, or with ``--largest-hmax`` the largest h_max certified at γ."""
    from ..errors import InputError
    from ..synthesis import design, design_max_h

    if largest_hmax:
        if gamma is None:
            raise InputError("--largest-hmax needs --gamma", field="--largest-hmax")
        return design_max_h(sys_, gamma, d, h_start=h_max, **kw)
    if h_max is None:
        raise InputError("is required (or use --gamma G --largest-hmax)", field="--hmax")
    return design(sys_, h_max, d, gamma=gamma, **kw)


def _certified_text(r, sys_, payload: dict, no_sim_bound: bool) -> str:
    """The CERTIFIED line, the controller's matrices and the lower bounds (added to ``payload``)."""
    from ..types import Controller
    from ..bounds import loop_lower_bounds
    from ._bounds import bounds_text

    d_min = getattr(r.certificate, "d_min", None)
    where = f"h_max = {r.h_max:.6g}" + ("" if r.d is None else f", d = {r.d:g}") + ("" if d_min is None else f", d_min = {d_min:g}")
    text = (f"CERTIFIED: γ = {r.gamma:.6g} at {where} ({r.condition}, {r.controller['kind'].upper()}, method {r.method}, "
            f"{r.iterations} iterations, {r.wall_time:.1f} s)")
    ctrl = r.controller
    if ctrl["kind"] == "sof":
        text += f"\n  F = {[[float(f'{x:.6g}') for x in row] for row in ctrl['F'].tolist()]}"
    else:
        for k in ("Ac", "Bc", "Cc", "Dc"):
            text += f"\n  {k} = {[[float(f'{x:.6g}') for x in row] for row in (ctrl[k].tolist() if hasattr(ctrl[k], 'tolist') else ctrl[k])]}"
    c = Controller.from_dict(ctrl)
    payload["lower_bounds"] = loop_lower_bounds(c.plant(sys_), c.F, r.h_max, r.d, sim=not no_sim_bound)
    return text + bounds_text(payload["lower_bounds"], r.gamma)


def _record_text(r, nc) -> str:
    """What stopped the design, the two DOF starts' γ (when the dynamics-started design ran) and the notes."""
    text = ""
    conv = getattr(r, "convergence", None)
    if conv:
        text += f"\n  {conv['text']}"
    if "dynamics_started_gamma" in r.extra:
        fmt = lambda g: "none" if g is None else f"{g:.6g}"
        nd = r.extra.get("norm_design") or {}
        first = ("screen-started (in θ)", "screen_started_gamma") if "screen_started_gamma" in r.extra else \
            ("SOF-started", "sof_started_gamma")
        text += (f"\n  DOF starts: {first[0]} γ = {fmt(r.extra.get(first[1]))}, dynamics-started γ = "
                 f"{fmt(r.extra.get('dynamics_started_gamma'))} (norm-design lower bound {fmt(nd.get('norm_lower_bound'))}); "
                 f"collapsed to SOF: {'yes' if r.collapsed_to_sof else 'no'}, order nc = {r.controller['nc'] if r.controller else nc}")
    for n in r.notes:
        text += f"\n  note: {n}"
    return text


def _norm_command(sys_, h_max, controller, nc, out, as_json, structure=None):
    """``--objective norm``: the norm-optimal controller of order nc (0 for SOF), a lower-bound-grade result."""
    from ..errors import InputError
    from ..synthesis import norm_design

    if h_max is None:
        raise InputError("is required with --objective norm", field="--hmax")
    if out is not None:
        raise InputError("--objective norm certifies nothing, so there is no certificate to write", field="--out")
    r = norm_design(sys_, h_max, nc if controller == "dof" else 0, structure=structure)
    payload = {"certified": False, "gamma": None, "iterations": r.evaluations, "controller": r.controller.to_dict(),
               **r.to_dict()}
    if as_json:
        emit_json(payload)
    else:
        what = f"DOF nc = {r.nc}" if r.nc else "SOF"
        text = (f"NORM DESIGN (lower bound, NOT certified): largest constant-delay H∞ norm {r.norm:.6g} over the vertices "
                f"and delays in [0, {h_max:g}] ({what}, start: {r.origin}, {r.evaluations} evaluations, {r.wall_time:.1f} s)"
                f"\n  every frozen loop stable on the check grid: {'yes' if r.stable else 'NO'}")
        for k, M in r.controller.to_dict().items():
            if k not in ("kind", "nc"):
                text += f"\n  {k} = {[[float(f'{x:.6g}') for x in row] for row in M]}"
        for n in r.notes:
            text += f"\n  note: {n}"
        click.echo(text)
    return 0 if r.stable and r.norm < float("inf") else 1
