"""A DOF sweep column runs the design ``jaxdelay design`` runs (issue 29): from a neighbour whose controller is a
static gain (B_c = C_c = 0) it runs the full design, with the dynamics-started design, not the descent from that
neighbour alone (which never leaves the static gain). The designs are stubbed: only the call is checked."""
import types

import numpy as np

from jaxdelay import load_system, synthesis
from jaxdelay._system import dof_to_Fbar
from jaxdelay.certificate import Certificate, dof_controller, sof_controller
from jaxdelay.sweep._work import _design_here


def _start(system, nc, Bc, Cc):
    Fbar = dof_to_Fbar(-np.eye(nc), Bc, Cc, np.ones((system.m, system.p)))
    return Certificate("corollary2", 0.5, None, 2.0, dof_controller(Fbar, system.m, system.p), {}, {})


def test_a_static_neighbour_in_a_dof_column_gets_the_full_design(monkeypatch):
    system = load_system("paper:2")
    m, p, nc = system.m, system.p, 2
    calls = []
    monkeypatch.setattr(synthesis, "design", lambda *a, **kw: calls.append(kw) or types.SimpleNamespace(certified=True))
    cases = [("dof", _start(system, nc, np.zeros((nc, p)), np.zeros((m, nc))), [None]),     # collapsed: full design
             ("dof", _start(system, nc, np.ones((nc, p)), np.zeros((m, nc))), [False]),     # dynamic: descent only
             ("dof", _start(system, nc, np.zeros((nc, p)), 1e-3 * np.ones((m, nc))), [False]),
             ("sof", Certificate("corollary1", 0.5, None, 2.0, sof_controller(np.ones((m, p))), {}, {}), [False])]
    for controller, start, explore in cases:
        calls.clear()
        _design_here(system, controller, 0.5, None, start, {"nc": nc} if controller == "dof" else {}, start)
        assert [c.get("explore") for c in calls] == explore, (controller, start.gain())
        assert all(c["warm_start"] is start for c in calls)
