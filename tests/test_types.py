"""The typed vocabulary (jaxdelay.types, jaxdelay.lmi.conditions) and the public names.

References: Controller round-trips against the paper's augmentation formulas (dof_to_Fbar /
Fbar_to_dof of _system, written independently); the condition registry against the paper's
four names; `jaxdelay.verify` being the function in fresh interpreters after each kind of import.
"""
import subprocess
import sys

import numpy as np
import pytest

import jaxdelay
from jaxdelay import Controller, InputError, LKPoint, SolveCount, Status
from jaxdelay._system import Fbar_to_dof, dof_to_Fbar
from jaxdelay.lmi.conditions import EXACT, NUMPY, get_condition, known_names, omega


@pytest.mark.parametrize("imports", [
    "import jaxdelay",
    "import jaxdelay; jaxdelay.load_system('paper:2')",
    "from jaxdelay import verify",
    "import jaxdelay.verification",
    "import jaxdelay.lmi.analysis",
    "import jaxdelay.cli",
    "import jaxdelay.synthesis, jaxdelay.sweep",
])
def test_verify_is_the_function_after_every_kind_of_import(imports):
    code = (f"{imports}\nimport jaxdelay\n"
            "assert callable(jaxdelay.verify) and jaxdelay.verify.__module__ == 'jaxdelay.verification', jaxdelay.verify\n"
            "s = jaxdelay.load_system('paper:3')\n"
            "c = jaxdelay.load_certificate(__import__('pathlib').Path(jaxdelay.__file__).parent / 'data/certificates/paper3_sof.json')\n"
            "r = jaxdelay.verify(s, c)\nassert r.certified in (True, False)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]


def test_every_public_name_resolves():
    for name in jaxdelay.__all__:
        assert getattr(jaxdelay, name) is not None, name


def test_dof_controller_blocks_match_the_augmentation_formulas():
    rng = np.random.default_rng(0)
    Ac, Bc, Cc, Dc = rng.normal(size=(3, 3)), rng.normal(size=(3, 2)), rng.normal(size=(1, 3)), rng.normal(size=(1, 2))
    k = Controller.dof(Ac, Bc, Cc, Dc)
    assert k.nc == 3 and k.m == 1 and k.p == 2 and k.is_dof
    np.testing.assert_array_equal(k.Fbar, dof_to_Fbar(Ac, Bc, Cc, Dc))
    parts = Fbar_to_dof(k.Fbar, 1, 2)
    for name in ("Ac", "Bc", "Cc", "Dc"):
        np.testing.assert_array_equal(getattr(k, name), parts[name])
    back = Controller.from_dict(k.to_dict())
    np.testing.assert_array_equal(back.Fbar, k.Fbar)
    assert not k.collapsed()
    assert Controller.dof(Ac, 0 * Bc, 0 * Cc, Dc).collapsed()
    assert k.plant(jaxdelay.load_system("paper:2")).n == 2 + 3


def test_sof_controller_and_bad_shapes():
    k = Controller.sof([[-1.0, 2.0]])
    assert k.kind == "sof" and k.nc == 0 and k.F.shape == (1, 2)
    assert not k.F.flags.writeable
    with pytest.raises(InputError, match="Bc must be 3×2"):
        Controller.dof(np.eye(3), np.ones((2, 2)), np.ones((1, 3)), np.ones((1, 2)))
    with pytest.raises(InputError, match="NaN or Inf"):
        Controller.sof([[np.nan]])
    # a 0-state DOF controller is D_c alone
    k0 = Controller.dof(None, None, None, [[0.5]])
    assert k0.nc == 0 and k0.collapsed()


def test_lkpoint_congruence_and_symmetrisation():
    rng = np.random.default_rng(1)
    X = rng.normal(size=(3, 3))
    P = X @ X.T + np.eye(3)
    T = rng.normal(size=(3, 3)) + 3 * np.eye(3)
    pt = LKPoint({"P": P + 1e-3 * np.triu(np.ones((3, 3)), 1), "Q": None}, 4.0)
    sym = pt.symmetrized()
    np.testing.assert_allclose(sym.P, sym.P.T)
    tr = sym.congruence(T)
    np.testing.assert_allclose(tr.P, T.T @ sym.P @ T, rtol=1e-12)
    assert tr.Q is None and pt.gamma == 2.0
    assert not pt.complete(["P", "Q"]) and sym.complete(["P"])


def test_certificate_point_keeps_every_lk_matrix():
    """A certificate's LK point carries the condition's further matrices (not only P, Q, R, S), γ² and
    the gain; its values() form is what the descent takes."""
    from jaxdelay.certificate import Certificate
    rng = np.random.default_rng(2)
    P, R, S, Z = (np.eye(2) * (k + 1) + 0.1 * rng.normal(size=(2, 2)) for k in range(4))
    cert = Certificate.make("wirtinger", 0.3, None, 1.5, Controller.sof([[1.0, -2.0]]), {"P": P, "R": R, "S": S, "Z": Z})
    pt = cert.point
    assert set(pt.mats) == {"P", "Q", "R", "S", "Z"} and pt.Q is None and pt["Z"] is Z
    assert pt.gamma2 == pytest.approx(2.25) and pt.gamma == pytest.approx(1.5)
    np.testing.assert_array_equal(pt.F, [[1.0, -2.0]])
    vals = pt.values()
    assert vals["gamma2"] == pt.gamma2 and vals["Z"] is Z and vals["P"] is P and "F" not in vals


def test_solve_count_and_status():
    c = SolveCount()
    c.add(["a", "b"])
    c += SolveCount(2, 3)
    assert (c.sdp, c.calls) == (3, 5)
    assert str(Status.NOT_CERTIFIED) == "not_certified" and Status("certified") is Status.CERTIFIED
    assert "verifier" in Status.CERTIFIED.meaning


def test_condition_registry_names_and_errors():
    names = known_names()
    for n in ("theorem1", "corollary1", "theorem2", "corollary2"):
        assert n in names
    assert get_condition(None, d=0.3).name == "theorem1"
    assert get_condition(None, dof=True).name == "corollary2"
    assert set(get_condition("theorem2", dof=True, d=0.1).names()) == {"P", "Q", "R", "S"}
    assert get_condition("corollary1").names() == ("P", "R", "S")
    with pytest.raises(InputError, match="needs a delay-rate bound"):
        get_condition("theorem1")
    with pytest.raises(InputError, match="DOF"):
        get_condition("theorem2", d=0.2)
    with pytest.raises(InputError, match="unknown condition 'jensen'"):
        get_condition("jensen")
    c, d, notes = get_condition("theorem1", d=1.5).resolve_rate(1.5)
    assert c.name == "corollary1" and d is None and "cannot help" in notes[0]


def test_paper_condition_blocks_equal_omega_in_every_backend():
    """Condition.negative is omega() with the coefficients computed by the condition (NumPy and exact)."""
    from fractions import Fraction

    s = jaxdelay.load_system("paper:1")
    rng = np.random.default_rng(2)
    n = s.n
    lk = {k: (lambda X: X @ X.T + np.eye(n))(rng.normal(size=(n, n))) for k in "PQRS"}
    F = rng.normal(size=(s.m, s.p))
    cond = get_condition("theorem1", d=0.5)
    (label, M), = cond.negative(s.vertex(1), F, lk, cond.coefficients(0.7, 0.5, NUMPY), 2.0, ops=NUMPY)
    np.testing.assert_allclose(M, omega(s.vertex(1), F, lk["P"], lk["Q"], lk["R"], lk["S"], 0.7, 2.0, 0.5), rtol=1e-14)
    coef = cond.coefficients(0.7, 0.5, EXACT)
    assert coef["h_inv2"] == 1 / Fraction(0.7) ** 2 and coef["one_minus_d"] == Fraction(1, 2)
