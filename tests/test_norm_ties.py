"""The norm design's choice among its end points: ties of the small-gain objective go to the smaller
constant-delay norm (the controller's own floor); a constant-delay objective keeps its minimum."""
import math

import numpy as np

from jaxdelay.synthesis._norm_design import _optimise


class _TwoBasins:
    """f(x) = 1 + min((x − 1)², (x + 1)²) (+ a tilt): two minima of (nearly) equal value at x = ±1;
    ``fine_norm`` (the stand-in constant-delay norm) is 2 + x, smaller at x = −1."""

    def __init__(self, robust, tilt=0.0):
        self.robust, self.tilt, self.count = robust, tilt, 0

    def __call__(self, x):
        self.count += 1
        x = np.asarray(x, float)
        a, b = (x - 1.0) ** 2, (x + 1.0) ** 2
        f = 1.0 + min(a.sum(), b.sum()) + self.tilt * float(x.sum() < 0)
        g = 2.0 * (x - 1.0) if a.sum() <= b.sum() else 2.0 * (x + 1.0)
        return float(f), g

    def stable(self, x):
        return True

    def bundle(self, x, delta):
        return self(x)[1][None, :]

    def fine_norm(self, x):
        return 2.0 + float(np.sum(x))


def _ends(obj):
    scored = [("right", np.array([0.8]), obj(np.array([0.8]))[0]), ("left", np.array([-0.8]), obj(np.array([-0.8]))[0])]
    return _optimise(obj, scored, [], max_iter=40, restarts=0)


def test_small_gain_ties_go_to_the_smaller_constant_delay_norm():
    x, f, origin = _ends(_TwoBasins(robust=True))
    assert origin == "left" and abs(x[0] + 1.0) < 1e-4 and math.isclose(f, 1.0, abs_tol=1e-8)


def test_constant_delay_objective_and_clear_winners_keep_the_minimum():
    # the constant-delay objective: the first of the equal minima (no tie-break by another measure)
    assert _ends(_TwoBasins(robust=False))[2] == "right"
    # a gap of 1 % in the small-gain value is no tie: the smaller value wins whatever its floor
    x, f, origin = _ends(_TwoBasins(robust=True, tilt=1e-2))
    assert origin == "right" and math.isclose(f, 1.0, abs_tol=1e-8)
