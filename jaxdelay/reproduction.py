"""The paper's Tables 1–3 (Parlakci 2023, Section 6) beside ours: six rows, three examples × SOF/DOF."""
from __future__ import annotations

import dataclasses
import math
import time

from ._system import load_system
from . import synthesis
from .synthesis import DesignResult

from .paper_tables import PAPER_ROWS, PaperRow  # noqa: F401  (re-exported: reproduce rows name them)
from .bounds import frozen_norm

KEYS = ("example", "controller", "condition", "paper_gamma", "paper_h_max", "paper_iterations", "gamma", "h_max", "iterations",
        "certified", "lower_bound")


@dataclasses.dataclass
class ReproduceRow:
    """Our answer to one :class:`PaperRow`: the certified γ at the paper's h_max (``design``), the
    largest certified h_max at the paper's γ (``max_h``), the lower bound on γ of our loop (the
    largest constant-delay H∞ norm over vertices and delays ≤ h_max), iterations and times.
    Every γ and h_max here passed the exact verifier; ``certified`` says whether both searches did."""

    paper: PaperRow
    design: DesignResult
    max_h: DesignResult | None = None
    lower_bound: float | None = None
    lower_bound_note: str | None = None
    time: float = 0.0
    h_max_time: float | None = None
    stronger: DesignResult | None = None  # the same row under a stronger condition (reproduce(condition=...))
    stronger_max_h: DesignResult | None = None

    @property
    def gamma(self) -> float | None:
        return self.design.gamma if self.design.certified else None

    @property
    def h_max(self) -> float | None:
        return self.max_h.h_max if self.max_h is not None and self.max_h.certified else None

    @property
    def certified(self) -> bool:
        return self.design.certified and (self.max_h is None or self.max_h.certified)

    def to_dict(self) -> dict:
        p, r, m = self.paper, self.design, self.max_h
        out = dict(zip(KEYS, (p.example, p.controller, p.condition, p.gamma, p.h_max, p.iterations, self.gamma, self.h_max,
                              r.iterations, self.certified, self.lower_bound)))
        out["time"] = self.time
        out["sdp_solves"] = r.sdp_solves
        if r.certified:
            out["collapsed_to_sof"] = r.collapsed_to_sof
        else:
            out["reasons"] = r.reasons
        if self.lower_bound_note:
            out["lower_bound_note"] = self.lower_bound_note
        if m is not None:
            out.update(h_max_certified=m.certified, h_max_iterations=m.iterations, h_max_time=self.h_max_time)
        if self.stronger is not None:
            sc, sm = self.stronger, self.stronger_max_h
            out["stronger"] = {"condition": sc.condition, "gamma": sc.gamma if sc.certified else None,
                               "h_max": sm.h_max if sm is not None and sm.certified else None,
                               "iterations": sc.iterations, "time": sc.wall_time}
        return out


def _lower_bound(system, row: PaperRow, r: DesignResult):
    """(bound, note) for a certified design: the largest constant-delay H∞ norm of its loop."""

    F = r.certificate.gain()
    if row.controller == "dof" and r.collapsed_to_sof:
        # B_c = C_c = 0: the controller states neither see y nor act on u, so the map w → z is that
        # of the static gain D_c (and the stiff augmented loop only strains the root finder)
        lb = frozen_norm(system, F[: system.m, : system.p], row.h_max)
    else:
        lb = frozen_norm(r.certificate.plant(system), F, row.h_max)
    if math.isfinite(lb):
        return lb, None
    # a verified certificate implies stability at every constant delay ≤ h_max: an "unstable" screen
    # here is the root finder's error on a stiff loop, not a bound
    return None, ("the batched screen reported an unstable frozen loop for a certified design "
                  "(root-finder error on a stiff loop); no lower bound")


def _row_design(system, row: PaperRow, warm, progress) -> DesignResult:
    """The row's design at the paper's h_max. With a warm start (a DOF row, from its SOF row) the design
    is also run as ``jaxdelay design`` runs it, without one, and the better certified result is kept (a
    warm start from a certificate at another h_max can lead the descent to a worse point: Example 1's
    DOF row, 0.10035 warm against 0.1001 cold); the SDP counts of both are in its ``solves``. A DOF row's
    first design is the default one, with the dynamics-started design; the second (cold) one is the
    SOF-started design only (its norm design would repeat the first one's: same plant, order and h_max)."""

    r = synthesis.design(system, row.h_max, row.d, controller=row.controller, nc=row.nc, progress=progress, warm_start=warm)
    if warm is None:
        return r
    cold = {"dynamics": False} if row.controller == "dof" else {}
    r2 = synthesis.design(system, row.h_max, row.d, controller=row.controller, nc=row.nc, progress=progress, **cold)
    best, other = (r2, r) if r2.certified and (not r.certified or r2.gamma < r.gamma) else (r, r2)
    best.solves += other.solves
    best.notes.append(f"the better of the designs with and without the SOF row's warm start "
                      f"(the other: γ {other.gamma if other.certified else 'not certified'})")
    return best


def reproduce_row(row: PaperRow, *, progress=None, max_h: bool = True, sof: ReproduceRow | None = None,
                  condition=None) -> ReproduceRow:
    """One row. A DOF row starts from ``sof`` (the SOF row of the same example): from its design when
    that is at the same h_max ("a DOF design starts from the best SOF"), else from its controller at
    the largest h_max it certified, and is also designed without that start (:func:`_row_design`); its largest-h_max search starts from the SOF row's result at the
    paper's γ, embedded exactly, so it is never below the SOF's. With ``condition`` (a stronger
    family, e.g. ``"wirtinger"``) the row is also designed under it, warm-started from our design
    under the paper's condition (and its largest-h_max search from that one's result)."""

    row = PaperRow(*row)
    system = load_system(f"paper:{row.example}")
    sof_d, sof_m = (sof.design, sof.max_h) if sof is not None else (None, None)
    warm = None
    if row.controller == "dof":
        if sof_d is not None and sof_d.certified and sof_d.h_max == row.h_max:
            warm = sof_d
        elif sof_m is not None and sof_m.certified:
            warm = sof_m
    t0 = time.perf_counter()
    r = _row_design(system, row, warm, progress)
    out = ReproduceRow(row, r, time=time.perf_counter() - t0)
    if r.certified:
        out.lower_bound, out.lower_bound_note = _lower_bound(system, row, r)
    if max_h:
        t1 = time.perf_counter()
        warm, h0 = (r if r.certified else None), row.h_max
        if row.controller == "dof" and sof_m is not None and sof_m.certified and sof_m.h_max >= row.h_max * 0.9:
            warm, h0 = sof_m, sof_m.h_max
        # the largest-h_max search of a DOF row continues from the row's design (or the SOF row's) without
        # the dynamics-started design at each h it tries (one norm design per bisection step is minutes)
        out.max_h = synthesis.design_max_h(system, row.gamma, row.d, controller=row.controller, nc=row.nc, h_start=h0,
                                 warm_start=warm, progress=progress,
                                 **({"dynamics": False} if row.controller == "dof" else {}))
        out.h_max_time = time.perf_counter() - t1
    if condition is not None:
        kw = dict(controller=row.controller, nc=row.nc, progress=progress, condition=condition)
        out.stronger = synthesis.design(system, row.h_max, row.d, warm_start=r if r.certified else None, **kw)
        if max_h:
            m0 = out.max_h if out.max_h is not None and out.max_h.certified else None
            out.stronger_max_h = synthesis.design_max_h(system, row.gamma, row.d, h_start=m0.h_max if m0 else row.h_max,
                                              warm_start=m0, **kw)
    return out


def reproduce(rows=PAPER_ROWS, *, progress=None, max_h: bool = True, on_start=None, on_row=None,
              condition=None) -> list[ReproduceRow]:
    """The paper's Tables 1–3 reproduced: every row in order (``jaxdelay reproduce``).

    Each DOF row starts from its example's SOF row when that ran first (:func:`reproduce_row`).

    Parameters
    ----------
    rows : sequence of PaperRow
        The rows (default: the six of :data:`PAPER_ROWS`).
    progress : callable or None
        Passed to every design.
    max_h : bool
        Also search the largest certified h_max at the paper's γ.
    on_start, on_row : callable or None
        Called with the paper row as each row starts, and with its :class:`ReproduceRow` as it completes.
    condition : str or None
        A stronger condition (e.g. ``"wirtinger"``) each row is also designed under.

    Returns
    -------
    list of ReproduceRow
        One per row; every γ and h_max in them passed the exact verifier.
    """
    out, sof = [], {}
    for row in rows:
        if on_start:
            on_start(row)
        o = reproduce_row(row, progress=progress, max_h=max_h, sof=sof.get(row[0]) if row[1] == "dof" else None,
                          **({"condition": condition} if condition is not None else {}))
        if row[1] == "sof":
            sof[row[0]] = o
        out.append(o)
        if on_row:
            on_row(o)
    return out


def format_table(rows) -> str:
    """The table of ``jaxdelay reproduce`` from ReproduceRows (or their dicts)."""
    rows = [r.to_dict() if isinstance(r, ReproduceRow) else r for r in rows]
    head = ("Ex", "ctrl", "condition", "paper γ", "paper h", "paper it", "our γ @paper h", "lower bound", "our h @paper γ",
            "our it", "time s", "certified")
    lines = []
    for r in rows:
        f = lambda x, fmt: "—" if x is None else format(x, fmt)
        lines.append((str(r["example"]), r["controller"].upper(), r["condition"], f(r["paper_gamma"], "g"), f(r["paper_h_max"], "g"),
                      str(r["paper_iterations"]), f(r["gamma"], ".5f"), f(r["lower_bound"], ".5f"), f(r["h_max"], ".4f"),
                      str(r["iterations"]), f(r.get("time"), ".1f"), "yes" if r["certified"] else "no"))
    if any("stronger" in r for r in rows):
        name = next(r["stronger"]["condition"] for r in rows if "stronger" in r)
        head = head + (f"{name} γ @paper h", f"{name} h @paper γ")
        lines = [l + ((f(r["stronger"]["gamma"], ".5f"), f(r["stronger"]["h_max"], ".4f")) if "stronger" in r else ("—", "—"))
                 for l, r in zip(lines, rows)]
    w = [max(len(h), *(len(l[i]) for l in lines)) for i, h in enumerate(head)]
    fmt = lambda cells: "  ".join(c.rjust(w[i]) if i not in (1, 2) else c.ljust(w[i]) for i, c in enumerate(cells))
    return "\n".join([fmt(head), fmt(["-" * x for x in w])] + [fmt(l) for l in lines])
