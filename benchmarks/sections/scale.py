"""Bench section ``scale`` (issue 28): the fixed-gain analysis SDP and a short SOF design at plant orders up to 24.

(Being written.)
"""
from __future__ import annotations

import os
import threading
import time

import numpy as np

TITLE = "SDP scale (issue 28): analysis at n = 4…24 and SOF design at n = 8, 16, the package's solver choice vs Clarabel"


def scale_plant(n: int, condition: str = "paper", seed: int = 0):
    """(plant, F, h_max, Condition): a random 2-vertex plant of order n (one input, two measurements,
    q = r = 1), open-loop stable with margin 1 and a delayed term of norm ~0.3, the zero gain and
    h_max = 0.3: an analysis far inside the feasible set, so that solvers are compared on speed."""
    from jaxdelay._system import make_system
    from jaxdelay.lmi.conditions import get_condition

    rng = np.random.default_rng(seed)
    verts = []
    for _ in range(2):
        A = rng.normal(size=(n, n)) / np.sqrt(n)
        A -= (np.linalg.eigvals(A).real.max() + 1.0) * np.eye(n)
        verts.append({"A": A, "Ah": 0.3 * rng.normal(size=(n, n)) / np.sqrt(n)})
    plant = make_system(Bw=rng.normal(size=(n, 1)), Bu=rng.normal(size=(n, 1)), Cz=rng.normal(size=(1, n)) / np.sqrt(n),
                        Cy=rng.normal(size=(2, n)), vertices=verts, **verts[0])
    cond = get_condition(None if condition == "paper" else condition, dof=False, d=None)
    return plant, np.zeros((1, 2)), 0.3, cond


def analysis_data(plant, F, h_max, cond, eps=None):
    """(FixedGainData, ConicData) of the fixed-gain SDP, as the package states it."""
    from jaxdelay.lmi._builders import EPS
    from jaxdelay.lmi._conic import FixedGainData
    from jaxdelay.lmi.conditions import NUMPY

    fg = FixedGainData(plant, cond, EPS if eps is None else eps)
    return fg, fg.data(F, cond.coefficients(h_max, None, NUMPY))


def verify_point(plant, F, h_max, cond, fg, x):
    """(verified, γ) of the solver's coordinates ``x`` through the package's certify step."""
    from jaxdelay.certificate import sof_controller
    from jaxdelay.lmi._certify import certify_values

    if x is None:
        return False, None
    mats, g2 = fg.unpack(x)
    cert, _, _ = certify_values(plant, sof_controller(F), dict(mats, gamma2=g2), h_max, None, None, cond)
    return cert is not None, None if cert is None else cert.gamma


class PeakRSS:
    """Peak resident memory over the start of a ``with`` block, sampled every 5 ms from /proc (native
    solvers allocate outside Python's tracemalloc)."""

    def __enter__(self):
        self.base = self.peak_abs = _rss()
        self._stop = threading.Event()
        self._t = threading.Thread(target=self._watch, daemon=True)
        self._t.start()
        return self

    def _watch(self):
        while not self._stop.wait(0.005):
            self.peak_abs = max(self.peak_abs, _rss())

    def __exit__(self, *exc):
        self._stop.set()
        self._t.join()
        self.peak_abs = max(self.peak_abs, _rss())
        self.peak = self.peak_abs - self.base
        return False


def _rss() -> int:
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    except OSError:
        return 0


def run(sizes, quick):
    return []
