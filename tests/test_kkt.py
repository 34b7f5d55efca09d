"""The structured KKT solver for CVXOPT (jaxdelay/lmi/_kkt.py, issue 28): the traced factors against the builder's
rows, the structured normal matrix against CVXOPT's own (scaled dense G, Gram product) at random scalings, and the
same optimum as CVXOPT's Cholesky KKT solver on small SDPs, the point passing the exact verifier."""
import numpy as np
import pytest

from jaxdelay.lmi import _backends, _kkt
from jaxdelay.lmi._conic import FixedGainData
from jaxdelay.lmi._builders import EPS
from jaxdelay.lmi.conditions import NUMPY, get_condition

cvxopt = pytest.importorskip("cvxopt")


def _data(n, condition, seed=0):
    from benchmarks.sections.scale import scale_plant

    plant, F, h, cond = scale_plant(n, condition, seed=seed)
    fg = FixedGainData(plant, cond, EPS)
    return plant, F, h, cond, fg, fg.data(F, cond.coefficients(h, None, NUMPY))


CASES = [(3, "paper"), (2, "wirtinger"), (2, "bessel-legendre-2")]


def _random_scaling(dims, rng):
    from cvxopt import matrix

    W = {"d": matrix(rng.uniform(0.5, 2.0, dims["l"])), "beta": [], "v": [], "r": [], "rti": []}
    W["di"] = matrix(1.0 / np.array(W["d"]))
    for k in dims["s"]:
        r = rng.standard_normal((k, k)) + 3.0 * np.eye(k)
        W["r"].append(matrix(r))
        W["rti"].append(matrix(np.linalg.inv(r).T))
    return W


@pytest.mark.parametrize("n,condition", CASES)
def test_operator_is_the_dense_G(n, condition):
    """G x and Gᵀ z from the traced factors equal CVXOPT's products with the dense G of the same data (its sgemv:
    lower triangles, off-diagonal entries doubled in Gᵀ z)."""
    from cvxopt import matrix, misc

    *_, data = _data(n, condition)
    kkt = _backends.structured_kkt(data)
    assert kkt is not None
    G, h, dims = _backends.cvxopt_form(data)
    G = G.toarray()
    assert np.array_equal(kkt.h, h) and kkt.dims == dims
    rng = np.random.default_rng(1)
    x, z = rng.standard_normal(G.shape[1]), rng.standard_normal(G.shape[0])
    assert np.allclose(kkt.matvec(x), G @ x, rtol=0, atol=1e-12 * np.abs(G @ x).max())
    ref = matrix(0.0, (G.shape[1], 1))
    misc.sgemv(matrix(G), matrix(z), ref, dims, trans="T")
    ref = np.array(ref).ravel()
    assert np.allclose(kkt.rmatvec(z), ref, rtol=0, atol=1e-12 * np.abs(ref).max())


@pytest.mark.parametrize("n,condition", CASES)
def test_structured_hessian_is_cvxopts(n, condition):
    """H from the factors' Grams equals Gsᵀ Gs, Gs = W⁻ᵀ G scaled and packed by CVXOPT's own routines, at a
    random scaling W (1e-10 relative)."""
    from cvxopt import matrix, misc

    *_, data = _data(n, condition)
    kkt = _backends.structured_kkt(data)
    G, _, dims = _backends.cvxopt_form(data)
    W = _random_scaling(dims, np.random.default_rng(2))
    Gs = matrix(G.toarray())
    misc.scale(Gs, W, trans="T", inverse="I")
    misc.pack2(Gs, dims, 0)
    Gp = np.array(Gs)[:dims["l"] + sum(k * (k + 1) // 2 for k in dims["s"])]
    dense = Gp.T @ Gp
    H = kkt.hessian([np.array(r) for r in W["rti"]], np.array(W["di"]).ravel() ** 2)
    assert np.abs(H - dense).max() <= 1e-10 * np.abs(dense).max()


@pytest.mark.parametrize("n,condition", [(3, "paper"), (3, "wirtinger")])
def test_same_optimum_as_cholesky_kkt(n, condition):
    """The structured solver reaches CVXOPT chol's optimum (solver tolerance 1e-6 relative) and its point passes
    the exact verifier."""
    from benchmarks.sections.scale import verify_point

    plant, F, h, cond, fg, data = _data(n, condition)
    chol = _backends.solve_cvxopt(data, kkt="chol")
    st = _backends.solve_cvxopt(data, kkt="structured")
    assert chol.status == st.status == "optimal"
    assert abs(st.objective - chol.objective) <= 1e-6 * abs(chol.objective)
    ok, g = verify_point(plant, F, h, cond, fg, st.x)
    assert ok and g is not None


def test_tracer_against_numpy():
    """sym(Σ L X Rᵀ) of a traced expression (products, transposes, blocks, slices, a non-symmetric unknown)
    equals the expression evaluated on NumPy matrices."""
    rng = np.random.default_rng(3)
    A, B = rng.standard_normal((4, 3)), rng.standard_normal((3, 3))

    def expr(P, X, ops):
        top = A @ P @ A.T + 2.0 * (A @ X[:, :3] @ A.T)
        mid = B @ P[..., :3, :3] - X[:3, :3].T
        M = ops.bmat([[top, A @ mid], [(A @ mid).T, -(P[:3, :3] @ B) - B.T @ P[:3, :3]]])
        return [(-1.0, M), (1.0, P + 0)]

    P0, X0 = rng.standard_normal((3, 3)), rng.standard_normal((3, 3))
    P0 = P0 + P0.T
    fac = _kkt.trace_blocks(lambda lk, g2, ops: expr(lk["P"], lk["X"], ops),
                            [("P", (3, 3), True), ("X", (3, 3), False)])
    for (sign, ref), blk in zip(expr(P0, X0, NUMPY), fac):
        k = ref.shape[0]
        got = np.zeros((k, k))
        for name, Xv in (("P", P0), ("X", X0)):
            if name in blk:
                Lc, Rc = blk[name]
                T = Lc.shape[1] // 3
                for t in range(T):
                    got += Lc[:, 3 * t:3 * t + 3] @ Xv @ Rc[:, 3 * t:3 * t + 3].T
        got = 0.5 * (got + got.T)
        assert np.allclose(got, -sign * 0.5 * (ref + ref.T), atol=1e-12)


def test_untraceable_builder_falls_back():
    """A builder the tracer cannot follow (a product of two unknowns) gives no structure, and data whose factors do
    not reproduce its rows are refused: CVXOPT's own KKT solver then solves them (same optimum)."""
    assert _kkt.trace_blocks(lambda lk, g2, ops: [(1.0, lk["P"] @ lk["P"])], [("P", (2, 2), True)]) is None
    *_, data = _data(3, "paper")
    good = data.structure()
    bad = _kkt.Structure(good.variables, [{k: (2.0 * L, R) for k, (L, R) in b.items()} for b in good.blocks])
    data.structure = lambda: bad
    assert _backends.structured_kkt(data) is None
    ref = _backends.solve_cvxopt(data, kkt="chol")
    raw = _backends.solve_cvxopt(data, kkt="structured")      # falls back to chol: the same iterations
    assert raw.status == "optimal" and raw.iterations == ref.iterations and raw.objective == ref.objective


def test_conditions_trace():
    """The conditions with conic data trace on a small plant: their factors reproduce the data's rows."""
    for name in ("corollary1", "wirtinger", "bessel-legendre-1", "free-matrix"):
        try:
            cond = get_condition(name, dof=False, d=None)
        except Exception:   # a name this version does not register
            continue
        from benchmarks.sections.scale import scale_plant

        plant, F, h, _ = scale_plant(2, "paper")
        fg = FixedGainData(plant, cond, EPS)
        data = fg.data(F, cond.coefficients(h, None, NUMPY))
        if data is None:    # no conic data of this builder (cvxpy states it): nothing for CVXOPT here
            continue
        assert _backends.structured_kkt(data) is not None, name


def test_setting_and_memory_estimate(monkeypatch):
    """The KKT setting is checked (a one-line error naming it); with the structured solver CVXOPT's estimate has no
    dense G, so it is far below the dense one for an SDP of many unknowns and large blocks."""
    from jaxdelay.errors import InputError
    from jaxdelay.lmi import _solvers

    monkeypatch.setenv(_backends.KKT_SETTING, "dense")
    with pytest.raises(InputError, match=_backends.KKT_SETTING):
        _backends.kkt_setting()
    monkeypatch.setenv(_backends.KKT_SETTING, "chol")
    assert not _backends.uses_structured_kkt(10 ** 6)
    monkeypatch.setenv(_backends.KKT_SETTING, "structured")
    assert _backends.uses_structured_kkt(1)
    cones = [("psd", 32), ("psd", 16), ("psd", 16), ("psd", 64)] + [("psd", 98)] * 4 + [("nonneg", 1)]
    dense = _solvers.memory_estimate(1825, cones, "CVXOPT")
    assert _solvers.memory_estimate(1825, cones, "CVXOPT", structured=True) < dense / 5


def test_bad_kkt_setting_is_refused_up_front(monkeypatch):
    """A bad JAXDELAY_CVXOPT_KKT stops an analysis before any solve, with the setting named (not a silent solver
    error and a fallback)."""
    from jaxdelay.errors import InputError
    from jaxdelay.lmi.analysis import analyze
    from benchmarks.sections.scale import scale_plant

    plant, F, h, _ = scale_plant(2, "paper")
    monkeypatch.setenv(_backends.KKT_SETTING, "fast")
    with pytest.raises(InputError, match=_backends.KKT_SETTING):
        analyze(plant, F, h)
