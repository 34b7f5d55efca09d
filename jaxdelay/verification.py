"""The independent verifier: is a certificate a proof?

Given a plant and a certificate, it checks P, Q, R, S > 0 and Ω < 0 at every vertex
(Parlakci 2023, eq. 8 / 19 / 25 / 27 via :func:`jaxdelay.lmi.conditions.omega`, or the matrices of
another registered :class:`~jaxdelay.lmi.conditions.Condition`), with no solver
involved. The decision is made in exact rational arithmetic on the stored (rounded) numbers: every
float is a dyadic rational, so Ω is formed exactly in rational arithmetic (GMP's ``mpq`` through
gmpy2; :class:`fractions.Fraction` gives the same values where gmpy2 is missing), scaled to an
integer matrix, and its definiteness decided by fraction-free (Bareiss) elimination, whose pivots
are the leading principal minors (Sylvester's criterion). No rounding error can make a
non-certificate pass. Floating-point eigenvalues are used only to report margins relative to each
matrix's scale, and to reject clear failures quickly.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from ._defaults import INTERIOR_SAMPLES
from ._system import System
from .certificate import Certificate, structure_violation
from .errors import InputError
from .lmi.conditions import EXACT, NUMPY, PaperCondition, Rational
from ._limits import system_sha256
from .interior import condition_interior_margins, interior_margins

try:
    from gmpy2 import mpz as _Int
except ImportError:  # pragma: no cover
    _Int = int

MARGINAL = 1e-9  # relative margin below which a valid certificate is flagged "marginal"


@dataclasses.dataclass
class VerificationReport:
    """Outcome of :func:`verify`. ``certified`` is True only when every check passed exactly.

    Attributes
    ----------
    certified : bool
        Every check passed in exact arithmetic. Always False when the closed loop is not affine in the
        polytope's weights (vertex LMIs are then no proof; ``vertex_certified`` says whether they passed).
    reasons : list of str
        Why not, one line per failed check (empty when certified).
    margins : dict
        Each checked matrix's relative margin: λ_min(M)/‖M‖₂ for M = P, Q, R, S (small when M is nearly
        singular) and −λ_max(Ω̃_i)/‖Ω̃_i‖₂ at vertex i, where Ω̃ = D^{-1/2} Ω̂ D^{-1/2} with D = |diag Ω̂|
        (invariant under diagonal rescaling of states, outputs and h_max; positive means the strict
        inequality holds). Floating point: information, not part of the decision.
    marginal : bool
        Certified, but the smallest margin is below :data:`MARGINAL` (a re-rounded copy may fail).
    notes : list of str
        What the checks prove beyond the obvious, and what was changed (e.g. the d ≥ 1 rule).
    vertex_certified : bool
        Every vertex check passed (for an affine polytope the same as ``certified``).
    interior : dict or None
        The interior samples' results when the vertex LMIs are no proof for the interior.
    """

    certified: bool
    reasons: list[str]
    margins: dict[str, float]
    marginal: bool = False
    notes: list[str] = dataclasses.field(default_factory=list)
    vertex_certified: bool = False
    interior: dict | None = None

    def to_dict(self) -> dict:
        """The report as a JSON-ready dict (``jaxdelay verify --json``).

        Returns
        -------
        dict
        """
        return dataclasses.asdict(self)


def _frac(M) -> np.ndarray:
    M = np.asarray(M, dtype=float)
    out = np.empty(M.shape, dtype=object)
    for idx, x in np.ndenumerate(M):
        out[idx] = Rational(x)  # exact: a float is a dyadic rational
    return out


def exact_positive_definite(M) -> bool:
    """Exact test that a symmetric rational matrix (object array of Fractions/ints) is positive definite.

    Scales to integers by the least common denominator, then runs symmetric Bareiss elimination:
    after step k the pivot equals the (k+1)-th leading principal minor, all of which are > 0 iff
    M is positive definite (Sylvester's criterion). No rounding anywhere.

    Parameters
    ----------
    M : array (k, k) of Fraction or int
        Symmetric (not checked).

    Returns
    -------
    bool

    Examples
    --------
    >>> from fractions import Fraction
    >>> import numpy as np
    >>> from jaxdelay.verification import exact_positive_definite
    >>> half = Fraction(1, 2)
    >>> exact_positive_definite(np.array([[Fraction(1), half], [half, half * half]], dtype=object))
    False
    """
    M = np.asarray(M, dtype=object)
    k = M.shape[0]
    if k == 0:
        return True
    den = 1
    for x in M.flat:
        den = math.lcm(den, int(Rational(x).denominator))
    A = [[_Int(int(Rational(M[i, j]) * den)) for j in range(k)] for i in range(k)]
    prev = 1
    for p in range(k):
        piv = A[p][p]
        if piv <= 0:
            return False
        rowp = A[p]
        for i in range(p + 1, k):
            Ai = A[i]
            aip = Ai[p]
            for j in range(i, k):  # upper triangle only: the trailing block stays symmetric
                Ai[j] = (Ai[j] * piv - aip * rowp[j]) // prev
        for i in range(p + 1, k):  # mirror the updated upper triangle
            for j in range(p + 1, i):
                A[i][j] = A[j][i]
        prev = piv
    return True


def _jacobi_margin(M) -> float:
    """−λ_max(D^{-1/2} M D^{-1/2}) / max|λ| with D = |diag(M)|: the margin of M < 0 after diagonal scaling.

    A congruence, so the sign is that of M < 0; but it is invariant under any diagonal change of
    variables (state coordinates, output scaling, the h_max in the S row), so a block such as
    −S/h_max² that is 10¹² times larger than the rest cannot make a sound certificate look marginal.
    """
    M = np.asarray(M, dtype=float)
    M = 0.5 * (M + M.T)
    if not np.all(np.isfinite(M)):
        return float("nan")
    dg = np.sqrt(np.abs(np.diag(M)))
    dg[dg == 0] = 1.0
    return _rel_margin(M / dg[:, None] / dg[None, :], negative=True)


def _rel_margin(M, negative: bool) -> float:
    M = np.asarray(M, dtype=float)
    M = 0.5 * (M + M.T)
    if not np.all(np.isfinite(M)):
        return float("nan")
    ev = np.linalg.eigvalsh(M)
    scale = max(abs(ev[0]), abs(ev[-1]))
    if scale == 0:
        return 0.0
    return float((-ev[-1] if negative else ev[0]) / scale)


def verify(system: System, cert: Certificate, *, interior_samples: int = INTERIOR_SAMPLES,
           seed: int = 0) -> VerificationReport:
    """Check a certificate independently. See the module docstring for the method.

    The matrices checked are the certificate's condition's (:class:`jaxdelay.lmi.conditions.Condition`):
    its positive-definite LK matrices (and any further positivity blocks it states), and its
    negative-definite blocks at every vertex, built by the same builder the solvers use.

    Parameters
    ----------
    system : the plant (not augmented; a DOF certificate is checked on ``cert.plant(system)``).
    cert : the claimed certificate.
    interior_samples : when the closed loop is not affine in the polytope weights (both sides of
        a product B_u F C_y, ... vary), vertex LMIs are no proof; this many interior points are
        then also checked (NumPy), which is evidence, never a proof.

    Returns
    -------
    VerificationReport
    """
    notes: list[str] = []
    margins: dict[str, float] = {}
    plant = cert.plant(system)
    F = cert.gain()
    cond = cert.condition_obj
    reasons = _shape_reasons(cert, plant, cond, F) + _plant_reasons(system, cert) + _structure_reasons(cert)
    if reasons:
        return VerificationReport(False, reasons, margins, notes=notes)
    if getattr(cert, "unknown_keys", None):
        notes.append(f"unknown top-level key(s) {', '.join(map(repr, cert.unknown_keys))} ignored: they are not part "
                     f"of the certificate's claim")
    if cond.rate_bound and cert.d is not None and cert.d >= 1:
        notes.append(f"d = {cert.d} >= 1: the Q term cannot help; this is no stronger than "
                     f"{'Corollary 1' if cond.family == 'paper' else cond.with_rate(False).name + ' without d'}")
    notes += cond.proof_notes()
    lk_f, lk_x = _symmetric_parts(cert, cond, notes)
    for (label, Mf), (_, Mx) in zip(cond.positive(lk_f, NUMPY), cond.positive(lk_x, EXACT)):
        margins[label] = _rel_margin(Mf, negative=False)
        if not margins[label] > 0:
            reasons.append(f"{label} is not positive definite (relative λ_min {margins[label]:.3g})")
        elif not exact_positive_definite(Mx):
            reasons.append(f"{label} is not positive definite in exact arithmetic (relative margin {margins[label]:.3g} is below rounding)")
    reasons += _vertex_checks(plant, cond, cert, F, lk_f, lk_x, margins)
    return _finish(plant, cert, F, reasons, margins, notes, interior_samples, seed)


FLOAT_MARGIN = 0.0  # the relative margin :func:`float_check` asks of every block (no proof at any value)


def float_check(system: System, cert: Certificate, margin: float = FLOAT_MARGIN) -> bool:
    """The verifier's float stage alone: every positivity block's relative λ_min and every vertex block's
    relative margin after diagonal scaling (the margins :func:`verify` reports) exceed ``margin``.

    Evidence, not a proof: float64 eigenvalues, no exact arithmetic. It ranks candidates that only the one kept
    needs :func:`verify` for (a design's starts on a large plant: ~3–5 s of exact arithmetic a candidate at
    order 66, against milliseconds here).

    Parameters
    ----------
    system : System
        The plant (not augmented).
    cert : Certificate
        The claimed certificate (its controller is taken to fit the plant; shapes are not checked).
    margin : float
        The relative margin asked of each block.

    Returns
    -------
    bool
    """
    plant, F, cond = cert.plant(system), cert.gain(), cert.condition_obj
    lk = {}
    for var in cond.variables():
        M = np.asarray(cert.lk[var.name], dtype=float)
        lk[var.name] = 0.5 * (M + M.T) if var.symmetric else M
    if not all(_rel_margin(M, negative=False) > margin for _, M in cond.positive(lk, NUMPY)):
        return False
    coef = cond.coefficients(cert.h_max, cert.d, NUMPY)
    return all(_jacobi_margin(M) > margin for i in range(plant.n_vertices)
               for _, M in cond.negative(plant.vertex(i), F, lk, coef, cert.gamma ** 2, ops=NUMPY))


def _structure_reasons(cert) -> list[str]:
    """A certificate that declares a controller structure (``structure``) must keep it."""
    declared = cert.extra.get("structure")
    if declared is None:
        return []
    try:
        why = structure_violation(declared, cert.controller)
    except InputError as e:
        why = e.message
    return [] if why is None else [f"the controller breaks its declared structure: {why}"]


def _plant_reasons(system, cert) -> list[str]:
    """A certificate that names its plant (``system_sha256``) proves nothing for another one."""

    want = cert.extra.get("system_sha256")
    if want is None or want == system_sha256(system):
        return []
    return [f"the certificate was made for another system (system_sha256 {str(want)[:12]}…, this plant has "
            f"{system_sha256(system)[:12]}…)"]


def _shape_reasons(cert, plant, cond, F) -> list[str]:
    n = plant.n
    reasons = []
    if F.shape != (plant.m, plant.p):
        reasons.append(f"gain is {F.shape[0]}×{F.shape[1]} but the plant needs {plant.m}×{plant.p}")
    for var in cond.variables():
        M = cert.lk.get(var.name)
        want = var.shape(n)
        if M is None:
            reasons.append(f"{var.name} is missing (the condition {cond.name} needs it)")
        elif M.shape != want:
            reasons.append(f"{var.name} is {M.shape[0]}×{M.shape[1]} but {cond.name} on a plant of order {n} needs {want[0]}×{want[1]}")
    return reasons


def _symmetric_parts(cert, cond, notes):
    """Float and exact versions of the LK matrices (symmetric parts of the symmetric ones: x'Mx
    depends only on (M + M')/2, so checking those is what the proof needs)."""
    lk_f, lk_x = {}, {}
    for var in cond.variables():
        M = np.asarray(cert.lk[var.name], dtype=float)
        Mx = _frac(M)
        if var.symmetric:
            if not np.array_equal(M, M.T):
                notes.append(f"{var.name} is not exactly symmetric (max asymmetry {np.abs(M - M.T).max():.3g}); its symmetric part is checked")
            M, Mx = 0.5 * (M + M.T), (Mx + Mx.T) * Rational(1, 2)
        lk_f[var.name], lk_x[var.name] = M, Mx
    return lk_f, lk_x


def _vertex_checks(plant, cond, cert, F, lk_f, lk_x, margins) -> list[str]:
    """Every negative-definite block of the condition at every vertex: a float margin first (clear
    failures are rejected there, and that vertex's exact blocks are not built), then the exact
    decision."""
    reasons = []
    coef_f = cond.coefficients(cert.h_max, cert.d, NUMPY)
    coef_x = cond.coefficients(cert.h_max, cert.d, EXACT)
    g2f, g2x = cert.gamma ** 2, Rational(cert.gamma) ** 2
    Fx = _frac(F)
    for i in range(plant.n_vertices):
        v = plant.vertex(i)
        blocks_f = cond.negative(v, F, lk_f, coef_f, g2f, ops=NUMPY)
        failed = []
        for label, Mf in blocks_f:
            key = f"{label}[{i + 1}]"
            what = ("Ω" if label == "Omega" else label) + f" at vertex {i + 1}"
            margins[key] = _jacobi_margin(Mf)
            if not np.isfinite(margins[key]):
                failed.append(f"{what} is not finite")
            elif margins[key] < -1e-6:
                failed.append(f"{what} is not negative definite (relative λ_max {-margins[key]:.3g})")
        reasons += failed
        if failed:
            continue  # rejected in floats: the exact blocks (the costly part) are not built
        vx = type(v)(*(None if M is None else _frac(M) for M in v))
        for label, Mx in cond.negative(vx, Fx, lk_x, coef_x, g2x, ops=EXACT):
            if not exact_positive_definite(-Mx):
                what = ("Ω" if label == "Omega" else label) + f" at vertex {i + 1}"
                reasons.append(f"{what} is not negative definite in exact arithmetic "
                               f"(relative margin {margins[f'{label}[{i + 1}]']:.3g})")
    return reasons


def _finish(plant, cert, F, reasons, margins, notes, interior_samples, seed) -> VerificationReport:
    vertex_ok = not reasons
    interior = None
    bad_products = plant.non_affine_products()
    if bad_products:
        msg = (f"{', '.join(bad_products)}: both sides vary over the polytope, so Ω is not affine in the weights "
               f"and vertex LMIs are no proof for the interior")
        reasons.append(msg)
        if interior_samples and vertex_ok:
            interior = _interior_check(plant, cert, F, interior_samples, seed)
            notes.append(f"interior: {interior['passed']} of {interior['samples']} sampled points satisfy Ω < 0 "
                         f"(worst relative margin {interior['worst_margin']:.3g}); evidence, not a proof")
            if interior["passed"] < interior["samples"]:
                a = ", ".join(f"{x:.3g}" for x in interior["worst_alpha"])
                reasons.append(f"Ω is not negative definite inside the polytope: at weights α = ({a}) its relative "
                               f"λ_max is {-interior['worst_margin']:.3g} (the vertex LMIs hold, the interior fails)")
    certified = not reasons
    valid = [v for k, v in margins.items() if np.isfinite(v)]
    marginal = bool(certified and valid and min(valid) < MARGINAL)
    if marginal:
        notes.append(f"certificate is only marginal: smallest relative margin {min(valid):.3g} < {MARGINAL:g}")
    return VerificationReport(certified, reasons, margins, marginal, notes, vertex_certified=vertex_ok, interior=interior)


def _interior_check(plant, cert, F, samples, seed):
    """Ω̂ < 0 at sampled interior points and edge points (batched JAX, :mod:`jaxdelay.interior`).

    Evidence, not a proof: a finite sample in float64. Margins are relative, as at the vertices.
    """

    cond = cert.condition_obj
    if isinstance(cond, PaperCondition):
        res = interior_margins(plant, F, cert.P, cert.Q, cert.R, cert.S, cert.h_max, cert.gamma, cert.d,
                               samples=int(samples), seed=seed)
    else:  # any other family: its own blocks (Wirtinger, Bessel–Legendre, ...)
        res = condition_interior_margins(plant, F, cond, cert.lk, cert.h_max, cert.gamma, cert.d,
                                         samples=int(samples), seed=seed)
    m = np.where(np.isfinite(res.margins), res.margins, -np.inf)
    inside = res.kind > 0  # vertices are decided exactly above; report only the other points
    mi = m[inside]
    k = int(np.argmin(mi)) if mi.size else None
    return {"samples": int(mi.size), "passed": int((mi > 0).sum()), "worst_margin": float(mi[k]) if mi.size else float("nan"),
            "worst_alpha": res.alpha[inside][k].tolist() if mi.size else None,
            "edge_points": int((res.kind == 1).sum()), "dirichlet_samples": int((res.kind == 2).sum()),
            "proof": False, "method": "float64 eigenvalues of Ω̂(α) at sampled α (batched JAX); evidence, not a proof"}
