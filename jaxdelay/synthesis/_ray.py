"""The ray search: a start's gain scaled along its ray, one fixed-gain analysis per half-decade."""
from __future__ import annotations


import numpy as np

from ..lmi.analysis import balancing_transform
from . import _warm
from ._options import DesignOptions
from ._warm import _within_bound



RAY_DECADES = 4       # the ray search probes the best start's gain ×10, ×100, … (this many decades up)
RAY_MAX_GAIN = 10 ** 4.5  # … up to the screen's largest gain magnitude (the ×√10 climb after it is not capped)



def _ray_search(system, plant, dof, h_max, d, cond, candidates, opts: DesignOptions, count, tries=2):
    """Scale the best certified gains along their ray: the best one on a log scale (one fixed-gain
    analysis per decade, RAY_DECADES up to RAY_MAX_GAIN, every decade probed until one does not certify:
    γ along a ray need not be unimodal, own:2 rises from |F| = 2.8 to 10 and falls to its optimum at ~3·10³),
    then ×√10 steps from the best decade while γ improves; and, as for the second best, ×√10 steps
    from the start itself (the ray's local optimum near it). Each distinct end point is a candidate.

    The screen finds good directions; the LMI is often far more sensitive to the gain's magnitude
    (Example 1 needs |F| ~ 10³–10⁴, and the best screened high gains are not certifiable)."""
    out = []
    for i, (c0, _) in enumerate(sorted(candidates, key=lambda x: x[0].gamma)[:tries]):
        probe = _RayProbe(system, plant, dof, h_max, d, cond, c0, opts, count)
        found = [probe.climb(0)]  # the local optimum of the ray near the start ...
        if i == 0:
            probe.decades()
            found.append(probe.climb(probe.best()))  # ... and the best one of the whole ray
        for k in dict.fromkeys(found):
            if k != 0:
                out.append((probe.certs[k], f"ray search (×{10 ** (k / 2):.3g})"))
    return out



class _RayProbe:
    """Fixed-gain analyses of F₀·10^(k/2) for k in half-decades along the ray of a start's gain (integer, or
    quarters of one in the fine climb)."""

    def __init__(self, system, plant, dof, h_max, d, cond, c0, opts: DesignOptions, count):
        self.args = (system, plant, c0.gain(), dof, h_max, d, cond, opts, count)
        self.certs, self.tried = {0: c0}, {0}
        # a structure's fixed part stays put: the ray scales θ (F̄ − F̄₀), not F̄
        self.base = np.zeros_like(c0.gain()) if opts.structure is None else opts.structure.F0
        self.norm = float(np.linalg.norm(c0.gain() - self.base))

    def at(self, k):
        """The certificate at half-decade ``k`` (None if it does not certify or lies outside the gain bound)."""
        if k not in self.tried:
            system, plant, F0, dof, h_max, d, cond, opts, count = self.args
            self.tried.add(k)
            F = self.base + (F0 - self.base) * 10 ** (k / 2)
            if _within_bound(F, opts.gain_bound, opts.gain_bound_kind):
                near = self.certs[min(self.certs, key=lambda j: abs(j - k))]  # balanced by the nearest probe's P
                c, _ = _warm._cert_start(system, plant, F, dof, h_max, d, cond, count, T=balancing_transform(near.P),
                                         exact=not _warm._ranked(plant))
                if c is not None:
                    self.certs[k] = c
        return self.certs.get(k)

    def decades(self):
        """Every decade up, until one does not certify (smaller gains: the ×√10 steps of :meth:`climb`)."""
        for j in range(1, RAY_DECADES + 1):
            if self.norm * 10 ** j > RAY_MAX_GAIN * 1.0001 or self.at(2 * j) is None:
                break

    def best(self):
        return min(self.certs, key=lambda k: self.certs[k].gamma)

    def climb(self, b, span=8, fine=False):
        """×√10 steps from probe ``b`` while γ falls by 0.1 % (at most ``span`` half-decades away);
        returns where it stopped. ``fine``: where a step fails, ×10^¼ and then ×10^⅛ are tried before giving
        up, and any fall of γ by 0.001 % counts (γ along the ray can have a narrow, shallow valley: Example 1,
        h_max 1.35, d 0.5, the walked-up gain |F| = 4.4·10⁴: γ 0.100106, ×10^⅛ 0.100064, ×10^¼ 0.100038, ×√10
        not certified)."""
        for step in (1, -1):
            k, s = b, step
            while abs(k + s) <= span + 2 * RAY_DECADES:
                c = self.at(k + s)
                if c is None or c.gamma >= self.certs[k].gamma * (1 - (1e-5 if fine else 1e-3)):
                    if fine and abs(s) > 0.25:
                        s /= 2
                        continue
                    break
                k += s
            if k != b:
                return k  # moving this way helped: no need to try the other
        return b



def _ray_refine(system, plant, dof, h_max, d, cond, cert, opts: DesignOptions, count):
    """The certificate of ``cert``'s gain scaled along its ray by the fine climb of :meth:`_RayProbe.climb`
    (×√10, ×10^¼, ×10^⅛ steps) at h_max, or None where no scaling lowers γ."""
    probe = _RayProbe(system, plant, dof, h_max, d, cond, cert, opts, count)
    k = probe.climb(0, span=4, fine=True)
    return probe.certs[k] if k != 0 else None
