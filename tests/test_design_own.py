"""The default design on an own plant whose best static gain is a high gain (issue 12).

own:2 (n = 3, 3 vertices, Theorem 1 at h_max = 4, d = 0.3): the certified γ of the scalar gain rises from
|F| ≈ 2.8 (the screen's best start, γ ≈ 5.70) to |F| = 10 and falls to ≈ 4.36 near |F| ≈ 3·10³. A
start search that stops at the first magnitude that does not improve, or a descent that only moves
the gain locally, ends 30 % above; the design must reach within 1 % of an independent scan of the
gain by the fixed-gain analysis.
"""
import numpy as np
import pytest

from jaxdelay import load_system
from jaxdelay.lmi.analysis import min_gamma
from jaxdelay.synthesis import design
from jaxdelay.verification import verify


@pytest.mark.slow  # about 1 min (the screen's compilation, 5 analyses at high gains, the design)
def test_own2_design_reaches_the_high_gain_optimum():
    s = load_system("own:2")
    h, d = 4.0, 0.3
    scan = [min_gamma(s, np.array([[F]]), h, d) for F in (2.83, 100.0, 1000.0, 3162.0, 10000.0)]
    g_scan = min(r.gamma for r in scan if r.certified)
    assert g_scan < 4.4  # the high-gain optimum exists (the low-gain start gives ≈ 5.70)
    r = design(s, h, d)
    assert r.certified and verify(s, r.certificate).certified
    assert r.gamma <= 1.01 * g_scan, (r.gamma, g_scan, r.certificate.gain())


def test_rejected_steps_try_four_distinct_trust_weights():
    """After rejections the descent tries τ_f ×10, ×0.1, ×100 the rejected one (it used to revisit ×1)."""
    from jaxdelay.synthesis._default import _Descent
    from jaxdelay.synthesis._options import DescentOptions

    s = load_system("own:2")
    n = s.n
    vals = {"P": np.eye(n), "Q": np.eye(n), "R": np.eye(n), "S": np.eye(n), "gamma2": 30.0}
    run = _Descent(s, np.array([[2.8]]), vals, 4.0, 0.3, DescentOptions())
    seen = [run.tau_f]
    stops = []
    for _ in range(4):
        stops.append(run.reject())
        seen.append(run.tau_f)
    assert stops == [False, False, False, True]
    assert len(set(np.round(np.log10(seen[:4]), 9))) == 4, seen
