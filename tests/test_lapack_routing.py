"""The batched LAPACK routing (jaxdelay/batched/lapack.py) that removes jaxlib 0.10's pool deadlock.

A LAPACK kernel of jaxlib 0.10 waits on the CPU pool it runs on only when its batch's flop estimate
reaches ``INLINE_WORK`` (below, it runs inline). The first group of tests reads every LAPACK call out
of the lowered program of each batched function, and of the norm design's objective under
``vmap(value_and_grad)``, and checks that no call carries a batch that the kernel would split: on the
code before the routing each call carried the whole stack (hundreds of systems). The second group
checks the routed values and derivatives against plain ``jnp.linalg`` (an independent computation).
"""
from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxdelay import delay_margin, hinf_norm, rightmost_roots, spectral_abscissa
from jaxdelay.batched import lapack

K = 300          # systems per stack: above the inline bound of their larger LAPACK operands


def _stack(n, seed=0, k=K):
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((k, n, n)) - 3.0 * np.eye(n)
    Ah = 0.3 * rng.standard_normal((k, n, n))
    B = rng.standard_normal((k, n, 1))
    C = rng.standard_normal((k, 1, n))
    D = np.zeros((k, 1, 1))
    return A, Ah, B, C, D


def _calls(fn, *args):
    return lapack.custom_call_batches(jax.jit(fn).lower(*args).as_text())


def _assert_inline(calls):
    assert calls, "no LAPACK call found: the probe reads nothing"
    for target, shape in calls:
        batch, mat = int(np.prod(shape[:-2])), shape[-2:]
        cplx = target.startswith(("lapack_z", "lapack_c"))
        # the kernel's own flop estimate is at most _flops (checked against jaxlib's source in lapack.py)
        assert batch == 1 or batch * lapack._flops(mat, cplx) < lapack.INLINE_WORK, (target, shape)


@pytest.mark.parametrize("n", [2, 4])
def test_every_lapack_call_of_the_batched_functions_runs_inline(n):
    A, Ah, B, C, D = _stack(n)
    h = np.full(K, 0.3)
    _assert_inline(_calls(lambda A, Ah, h: spectral_abscissa(A, Ah, h), A, Ah, h))
    _assert_inline(_calls(lambda A, Ah, h: rightmost_roots(A, Ah, h), A, Ah, h))
    _assert_inline(_calls(lambda A, Ah, B, C, D, h: hinf_norm(A, Ah, B, C, D, h), A, Ah, B, C, D, h))
    _assert_inline(_calls(lambda A, Ah: delay_margin(A, Ah), A, Ah))


def test_the_norm_design_objective_under_vmap_of_value_and_grad_runs_inline():
    """The computation that hung with the default pool (a dynamics-started design): a population
    of controllers, each loop's H∞ norm and its gradient, in one vmapped program."""
    A, Ah, B, C, D = _stack(3, k=200)

    def loss(a, ah, b, c, d):
        return hinf_norm(a, ah, b, c, d, 0.3)

    vg = jax.vmap(jax.value_and_grad(loss, argnums=(0, 1)))
    calls = _calls(vg, A, Ah, B, C, D)
    _assert_inline(calls)
    assert max(int(np.prod(s[:-2])) for _, s in calls) > 1     # routed in sub-batches, not one by one


def test_the_probe_sees_the_whole_batch_of_an_unrouted_call():
    """The check above can fail: ``jnp.linalg`` called directly hands LAPACK the whole stack."""
    A = jnp.asarray(_stack(4, k=1000)[0])
    with pytest.raises(AssertionError):
        _assert_inline(_calls(jax.vmap(jnp.linalg.eigvals), A))
    _assert_inline(_calls(jax.vmap(lapack.eigvals), A))


def test_inline_batch_matches_jaxlib_s_threshold():
    """jaxlib 0.10 runs a batch inline when batch · cost < 2·10⁵ (cost 10 n³ for real geev)."""
    assert lapack.inline_batch((6, 6), cplx=False) == (200_000 - 1) // 2160 == 92
    assert lapack.inline_batch((40, 40), cplx=False) == 1
    assert lapack.inline_batch((8, 8), svd=True) == 1          # jaxlib 0.9's batched SVD fans out from 8 × 8


def _rand(shape, seed, cplx=False):
    rng = np.random.default_rng(seed)
    X = rng.standard_normal(shape)
    return X + 1j * rng.standard_normal(shape) if cplx else X


@pytest.mark.parametrize("cplx", [False, True])
def test_routed_values_equal_jnp_linalg(cplx):
    A = jnp.asarray(_rand((500, 5, 5), 1, cplx))
    R = jnp.asarray(_rand((500, 5, 2), 2, cplx))
    H = A @ jnp.conj(jnp.swapaxes(A, -1, -2))
    np.testing.assert_allclose(jnp.sort_complex(lapack.eigvals(A)), jnp.sort_complex(jnp.linalg.eigvals(A)),
                               rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(lapack.solve(A, R), jnp.linalg.solve(A, R), rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(lapack.eigvalsh(H), jnp.linalg.eigvalsh(H), rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(lapack.svd(A, compute_uv=False), jnp.linalg.svd(A, compute_uv=False), rtol=1e-10)
    # broadcasting a single right-hand side over the stack, and nested vmaps
    np.testing.assert_allclose(jax.vmap(lapack.solve, in_axes=(0, None))(A, R[0]),
                               jnp.linalg.solve(A, jnp.broadcast_to(R[0], R.shape)), rtol=1e-9, atol=1e-9)
    w = jax.vmap(jax.vmap(lapack.eigvalsh))(H.reshape(20, 25, 5, 5)).reshape(500, 5)
    np.testing.assert_allclose(w, jnp.linalg.eigvalsh(H), rtol=1e-10, atol=1e-10)


def _objective(lin, a):
    """A scalar of every routed function, at a point where each is differentiable."""
    n = a.shape[-1]
    return (jnp.max(lin.eigvals(a).real) + jnp.sum(lin.solve(a + 5.0 * jnp.eye(n), jnp.ones((n, 2))))
            + lin.svd(a, compute_uv=False)[0] + lin.eigvalsh(a @ a.T)[-1])


class _Plain:
    eigvals = staticmethod(jnp.linalg.eigvals)
    solve = staticmethod(jnp.linalg.solve)
    eigvalsh = staticmethod(jnp.linalg.eigvalsh)
    svd = staticmethod(jnp.linalg.svd)


def test_routed_derivatives_equal_jax_s_in_both_modes_and_under_vmap():
    a = jnp.asarray(_rand((200, 5, 5), 3))
    ours, ref = partial(_objective, lapack), partial(_objective, _Plain)
    (v1, g1), (v2, g2) = jax.vmap(jax.value_and_grad(ours))(a), jax.vmap(jax.value_and_grad(ref))(a)
    np.testing.assert_allclose(v1, v2, rtol=1e-10)
    np.testing.assert_allclose(g1, g2, rtol=1e-7, atol=1e-8)
    t = jnp.asarray(_rand((200, 5, 5), 4))
    j1 = jax.jvp(jax.vmap(ours), (a,), (t,))[1]
    j2 = jax.jvp(jax.vmap(ref), (a,), (t,))[1]
    np.testing.assert_allclose(j1, j2, rtol=1e-7, atol=1e-8)
    _assert_inline(_calls(jax.vmap(jax.value_and_grad(ours)), a))


def test_the_bench_baseline_is_really_unrouted_and_leaves_no_trace():
    """``unrouted()`` (the bench's baseline) must not reuse a routed trace of a jitted function, nor leave
    its own behind: the same call lowers with the whole batch inside the block and routed after it."""
    A, Ah, *_ = _stack(4, k=1000)
    h = np.full(1000, 0.3)
    f = lambda A, Ah, h: spectral_abscissa(A, Ah, h)
    _assert_inline(_calls(f, A, Ah, h))
    with lapack.unrouted():
        with pytest.raises(AssertionError):
            _assert_inline(_calls(f, A, Ah, h))
    _assert_inline(_calls(f, A, Ah, h))
