"""simulate against scipy solve_ivp (method of steps), loops, broadcasting, jit cache and gradients."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from jaxdelay.batched import simulate
from jaxdelay.batched._simulate import _simulate_batched

A0 = np.array([[0.0, 1.0], [-2.0, -0.5]])
A1 = np.array([[0.0, 0.0], [-0.5, 0.3]])
AH = np.array([[0.0, 0.0], [-1.0, -0.2]])
B = np.array([[0.0], [1.0]])
C = np.array([[1.0, 0.0], [0.0, 1.0]])
D = np.array([[0.0], [0.5]])
T = 5.0
wf = lambda t: np.sin(2 * t) * np.exp(-0.1 * t) + 0.3 * np.cos(5 * t)
hf = lambda t: 0.5 + 0.3 * np.sin(t)          # time-varying, ḣ ≤ 0.3
Af = lambda t: A0 + np.sin(0.7 * t) * A1      # a smoothly varying parameter


def method_of_steps(Afun, hfun, wfun, T, chunk):
    """Independent reference: solve_ivp on consecutive intervals shorter than the smallest delay, so
    x(t − h(t)) always falls in an interval already solved (dense output), zero before t = 0."""
    sols = []

    def hist(s):
        if s <= 0:
            return np.zeros(2)
        for so in reversed(sols):
            if so.t[0] <= s <= so.t[-1] + 1e-15:
                return so.sol(s)
        raise AssertionError(f"history at {s} not yet known")

    t0, x0 = 0.0, np.zeros(2)
    while t0 < T - 1e-12:
        t1 = min(t0 + chunk, T)
        f = lambda s, x: Afun(s) @ x + AH @ hist(s - hfun(s)) + B[:, 0] * wfun(s)
        so = solve_ivp(f, (t0, t1), x0, dense_output=True, rtol=1e-10, atol=1e-12)
        sols.append(so)
        x0, t0 = so.y[:, -1], t1
    return hist


@pytest.fixture(scope="module")
def reference():
    return method_of_steps(Af, hf, wf, T, chunk=0.19)


def rel_l2(a, b):
    return np.linalg.norm(a - b) / np.linalg.norm(b)


def test_matches_solve_ivp_varying_delay_and_parameter(reference):
    dt = 1e-3
    t = np.arange(int(round(T / dt))) * dt
    A = np.stack([Af(s) for s in t])                  # per-step matrices (steps, n, n)
    r = simulate(A, AH, B, C, D, hf(t), wf(t)[:, None], dt)
    xr = np.array([reference(s) for s in t])
    zr = xr @ C.T + wf(t)[:, None] * D[:, 0]
    assert r.z.shape == (len(t), 2) and r.x.shape == (len(t), 2)
    assert rel_l2(np.asarray(r.z), zr) < 1e-4        # target 1e-3; Heun gives ~1e-6
    assert rel_l2(np.asarray(r.x), xr) < 1e-4


def test_second_order_convergence(reference):
    errs = []
    for dt in (2e-2, 1e-2):
        t = np.arange(int(round(T / dt))) * dt
        A = np.stack([Af(s) for s in t])
        r = simulate(A, AH, B, C, D, hf(t), wf(t)[:, None], dt)
        errs.append(rel_l2(np.asarray(r.x), np.array([reference(s) for s in t])))
    assert 3.0 < errs[0] / errs[1] < 5.5      # ≈ 4 for order 2


def test_zero_delay_equals_delay_free_and_subgrid_delay_converges():
    dt = 1e-3
    t = np.arange(3000) * dt
    ref = solve_ivp(lambda s, x: (A0 + AH) @ x + B[:, 0] * wf(s), (0, t[-1]), np.zeros(2), t_eval=t, rtol=1e-11, atol=1e-13).y.T
    r = simulate(A0, AH, B, C, D, np.zeros(len(t)), wf(t)[:, None], dt)
    assert rel_l2(np.asarray(r.x), ref) < 1e-5
    # h < dt reads between x_k and the predictor; against the same delay resolved by 6 steps of dt/20
    h = 0.3 * dt
    r = simulate(A0, AH, B, C, D, np.full(len(t), h), wf(t)[:, None], dt)
    tf = np.arange(20 * len(t)) * dt / 20
    fine = simulate(A0, AH, B, C, D, np.full(len(tf), h), wf(tf)[:, None], dt / 20)
    xf = np.asarray(fine.x)[::20]
    assert rel_l2(np.asarray(r.x), xf) < 1e-5
    assert rel_l2(xf, ref) > 1e-5            # the tiny delay is visible: not the delay-free answer


def test_batch_equals_loop_and_vmap():
    rng = np.random.default_rng(0)
    dt, steps = 1e-2, 300
    w = rng.normal(size=(3, steps, 1))
    h = np.stack([np.full(steps, 0.2), hf(np.arange(steps) * dt), np.full(steps, 0.7)])
    Ab = np.stack([A0, A0 + 0.1 * A1, A0 - 0.1 * A1])
    r = simulate(Ab, AH, B, C, D, h, w, dt, h_max=1.0)
    loop = np.stack([np.asarray(simulate(Ab[i], AH, B, C, D, h[i], w[i], dt, h_max=1.0).z) for i in range(3)])
    np.testing.assert_allclose(np.asarray(r.z), loop, atol=1e-13)
    vm = jax.vmap(lambda a, hh, ww: simulate(a, AH, B, C, D, hh, ww, dt, h_max=1.0).z)(Ab, h, w)
    np.testing.assert_allclose(np.asarray(vm), loop, atol=1e-13)
    # under vmap h is traced: the buffer holds the whole run, same answer
    vm2 = jax.vmap(lambda a, hh, ww: simulate(a, AH, B, C, D, hh, ww, dt).z)(Ab, h, w)
    np.testing.assert_allclose(np.asarray(vm2), loop, atol=1e-13)
    # energies
    np.testing.assert_allclose(np.asarray(r.energy_z), dt * (loop ** 2).sum(axis=(1, 2)), rtol=1e-12)


def test_jit_traces_once_per_shape():
    rng = np.random.default_rng(1)
    before = _simulate_batched._cache_size()
    for _ in range(3):
        simulate(A0, AH, B, C, D, np.full(200, 0.5), rng.normal(size=(2, 200, 1)), 1e-2, h_max=0.5, save_x=False)
    assert _simulate_batched._cache_size() - before == 1
    traces = []

    @jax.jit
    def f(w):
        traces.append(1)
        return simulate(A0, AH, B, C, D, 0.5, w, 1e-2, h_max=0.5).z

    for _ in range(3):
        f(rng.normal(size=(200, 1)))
    assert len(traces) == 1


def test_grad_matches_finite_differences():
    dt, steps = 1e-2, 300
    w = np.sin(np.arange(steps) * dt)[:, None]
    h = np.full(steps, 0.4)

    def energy(a):
        return simulate(A0.at[1, 0].set(a) if isinstance(A0, jax.Array) else jnp.asarray(A0).at[1, 0].set(a), AH, B, C, D, h, w, dt, h_max=0.4).energy_z

    g = jax.grad(energy)(-2.0)
    eps = 1e-6
    fd = (float(energy(-2.0 + eps)) - float(energy(-2.0 - eps))) / (2 * eps)
    assert abs(float(g) - fd) < 1e-6 * (1 + abs(fd))
    # w ↦ z is linear: the gradient of ½‖z‖² is G*G w, so <∇, w> = ‖z‖²
    gw = jax.grad(lambda w: 0.5 * simulate(A0, AH, B, C, D, h, w, dt, h_max=0.4).energy_z)(w)
    ez = float(simulate(A0, AH, B, C, D, h, w, dt, h_max=0.4).energy_z)
    assert abs(float(jnp.sum(gw * w)) - ez) < 1e-10 * ez


def test_dtypes():
    dt, steps = 1e-2, 100
    w32 = np.ones((steps, 1), np.float32)
    r = simulate(A0.astype(np.float32), AH.astype(np.float32), B.astype(np.float32), C.astype(np.float32), D.astype(np.float32), np.float32(0.3), w32, dt)
    assert r.z.dtype == jnp.float32
    r64 = simulate(A0, AH, B, C, D, 0.3, w32.astype(np.float64), dt)
    assert r64.z.dtype == jnp.float64
    assert rel_l2(np.asarray(r.z, np.float64), np.asarray(r64.z)) < 1e-5


def test_memory_is_not_steps_times_history():
    # reverse mode (used by the adversarial power iteration) keeps per-step residuals of the size of
    # the state/outputs, never the history buffer per step
    steps, dt, hmax = 2000, 1e-3, 0.6
    f = lambda w: simulate(A0, AH, B, C, D, np.full(steps, hmax), w, dt, h_max=hmax, save_x=False).energy_z
    _, vjp = jax.vjp(f, jnp.ones((steps, 1)))
    residual = sum(x.size for x in jax.tree_util.tree_leaves(vjp) if hasattr(x, "size"))
    L = int(np.ceil(hmax / dt)) + 2
    assert residual < 40 * steps            # a few per-step vectors of length n, r, q
    assert residual < steps * L * 2 / 50    # far below steps × history
    # forward: XLA's temporary buffers are the ring buffer and the outputs, not steps × L
    comp = jax.jit(f).lower(jnp.ones((steps, 1))).compile()
    mem = comp.memory_analysis()
    if mem is not None and getattr(mem, "temp_size_in_bytes", None) is not None:
        assert mem.temp_size_in_bytes < 8 * steps * L * 2 / 20
