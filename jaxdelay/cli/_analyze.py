"""``jaxdelay analyze SYSTEM --gain GAIN --hmax H``: smallest certified γ for a fixed controller."""
from __future__ import annotations

from pathlib import Path

import click

from ._bounds import bounds_text
from ._common import check_writable, emit_json, finite_float, nonneg_float, parse_matrix, positive_float, write_out


def _start_certificate(text: str):
    """The certificate file given as --gain (JSON), for :func:`jaxdelay.lmi.analysis.analyze`'s ``start``
    (embedded when --condition names a stronger condition); None for a literal or a .mat file."""
    from .._limits import is_file

    if not is_file(text) or Path(text).suffix.lower() == ".mat":
        return None
    from ..certificate import load_certificate

    return load_certificate(text)


def read_gain(text: str):
    """A matrix literal, a certificate file whose controller is taken (SOF F or DOF blocks), or a
    ``.mat`` controller file (:func:`jaxdelay.interop.load_mat_controller`)."""
    from .._limits import is_file
    from ..errors import InputError

    if is_file(text) and Path(text).suffix.lower() == ".mat":
        from ..interop import load_mat_controller

        return load_mat_controller(text)
    if is_file(text):
        from ..certificate import load_certificate

        c = load_certificate(text)
        return c.controller
    if text.strip().startswith("[") or text.strip().lstrip("-").replace(".", "", 1).isdigit():
        return parse_matrix(text, "--gain")
    raise InputError("neither a matrix literal like '[[-7.1, 0.45]]' nor an existing certificate file",
                     text if len(text) <= 80 else text[:77] + "…", "--gain")


def _loop_bounds(sys_, controller, h_max, d, sim: bool) -> dict:
    """Lower bounds of the loop of ``controller`` (a gain or a certificate's controller)."""
    from ..types import Controller
    from ..bounds import loop_lower_bounds

    c = Controller.coerce(controller, sys_.m, sys_.p)
    return loop_lower_bounds(c.plant(sys_), c.F, h_max, d, sim=sim)


@click.command("analyze")
@click.argument("system")
@click.option("--gain", required=True, help="Gain F as a matrix literal like '[[-7.1, 0.45]]', or a certificate file (its controller, SOF or DOF, is used).")
@click.option("--hmax", "h_max", type=float, required=True, callback=positive_float("--hmax"), help="Delay bound h_max > 0.")
@click.option("--d", "d", type=float, default=None, callback=nonneg_float("--d"),
              help="Delay-rate bound ḣ ≤ d: uses Theorem 1 (2 for DOF). Absent: Corollary 1 (2), any delay rate. d ≥ 1 falls back to Corollary 1.")
@click.option("--dmin", "d_min", type=float, default=None, callback=finite_float("--dmin"), help="Lower delay-rate bound d_min ≤ ḣ (two-sided, with --d; needs --condition wirtinger, bessel-legendre-N or free-matrix, whose two-sided form splits the integral state at t−h(t) and checks the corners ḣ ∈ {d_min, d}). Absent: ḣ unbounded below (the paper's setting). A negative value: --dmin=-0.5 or --dmin -0.5.")
@click.option("--gamma", type=float, default=None, callback=positive_float("--gamma"),
              help="Only decide whether γ = GAMMA is certified (the certificate is written at GAMMA).")
@click.option("--largest-hmax", is_flag=True, help="With --gamma: bisect for the largest certified h_max (starting from --hmax as a bracket hint).")
@click.option("--condition", default=None, metavar="NAME",
              help="LMI condition: the paper's (default, by --d and the controller kind), wirtinger, bessel-legendre-N or free-matrix (rate-bounded with --d).")
@click.option("--out", "out", default=None, help="Write the verified certificate (JSON) here (atomically).")
@click.option("--no-sim-bound", is_flag=True, help="Skip the simulated-gain lower bound (the constant-delay H∞ norms are always reported).")
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object (keys certified, gamma, lower_bounds, ...) on stdout.")
def command(system, gain, h_max, d, gamma, largest_hmax, condition, out, as_json, no_sim_bound=False, d_min=None):
    """Smallest certified γ of the closed loop of SYSTEM with a fixed gain, at delay bound h_max.

    One SDP in (P, Q, R, S, γ²) (Parlakci 2023, Theorem 1 / Corollary 1; Theorem 2 / Corollary 2
    for a DOF certificate). The answer is certified only after the independent exact verifier
    accepts the solver's matrices. Exit 0 when certified, 1 when not.
    """
    from .._system import load_system
    from ..errors import InputError
    from ..lmi.analysis import analyze, max_h

    out_p = check_writable(out)
    sys_ = load_system(system)
    controller = read_gain(gain)
    start = _start_certificate(gain)
    dof = bool(getattr(controller, "is_dof", False)) or (isinstance(controller, dict) and controller.get("kind") == "dof")
    if condition is not None or d_min is not None:
        from ..lmi import check_sdp_size
        from ..lmi.conditions import get_condition
        from ..types import Controller

        cond = get_condition(condition, dof=dof, d=d, field="--condition", d_min=d_min, d_min_field="--dmin")
        c = Controller.coerce(controller, sys_.m, sys_.p)
        check_sdp_size(c.plant(sys_), cond, h_max, d, field="--condition")  # before any solve; analyze checks again
    notes = []
    if d is not None and d >= 1 and d_min is None:  # the d ≥ 1 rule (Condition.resolve_rate): the any-rate form, d dropped
        from ..lmi.analysis import resolve_condition
        condition, d, notes = resolve_condition(condition, dof, d)
    if largest_hmax:
        if gamma is None:
            raise InputError("--largest-hmax needs --gamma", field="--largest-hmax")
        res = max_h(sys_, controller, gamma, d, h_start=h_max, condition=condition, d_min=d_min)
        cert = res.certificate
        payload = {"certified": res.certified, "gamma": gamma if res.certified else None, "h_max": res.h_max,
                   "d": d, **({"d_min": d_min} if d_min is not None else {}), "note": res.note, "bisection": [{"h_max": h, "certified": ok, "gamma_solver": g} for h, ok, g in res.history],
                   "notes": notes}
        certified = res.certified
        text = (f"largest certified h_max at γ = {gamma:g}: {res.h_max:.6g}" if certified else f"no certified h_max at γ = {gamma:g}") + f"\n  note: {res.note}"
    else:
        res = analyze(sys_, controller, h_max, d, gamma, condition=condition, start=start, d_min=d_min)
        cert = res.certificate
        certified = res.certified
        payload = res.to_dict()
        payload["notes"] = notes + payload.get("notes", [])
        bounds = _loop_bounds(sys_, controller, h_max, d, not no_sim_bound)
        payload["lower_bounds"] = bounds
        if certified:
            text = f"CERTIFIED: γ = {res.gamma:.6g} at h_max = {h_max:g}" + ("" if d is None else f", d = {d:g}") + ("" if d_min is None else f", d_min = {d_min:g}") + f" ({res.condition}, {res.solver}, {res.wall_time:.2f} s)"
        elif bounds["unstable_at_h"] is not None:
            text = f"NOT CERTIFIED: closed loop unstable at h = {bounds['unstable_at_h']:.4g} (≤ h_max = {h_max:g}); no γ can be certified"
        else:
            est = "" if res.gamma_solver is None else f" (solver's unverified estimate γ ≈ {res.gamma_solver:.6g})"
            text = f"NOT CERTIFIED at h_max = {h_max:g}{est}\n" + "\n".join(f"  reason: {r}" for r in res.reasons)
        text += bounds_text(bounds, res.gamma if certified else None) if bounds["unstable_at_h"] is None else ""
        for n in payload["notes"]:
            text += f"\n  note: {n}"
    text += write_out(cert, out_p, payload)
    if as_json:
        emit_json(payload)
    else:
        click.echo(text)
    return 0 if certified else 1
