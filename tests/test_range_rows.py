"""range_rows: the screens' one compiled program per plant shape gives range_details' values for any batch and
any number of delays (issue 28, item 5: fewer programs compiled in a first run)."""
import jax
import numpy as np

from jaxdelay.batched import range_details
from jaxdelay.batched import _hinf_range
from jaxdelay.batched._hinf_range import ROW_BLOCK, ROW_DELAYS, range_rows


def _systems(shape, n, seed):
    rs = np.random.default_rng(seed)
    A = rs.normal(size=shape + (n, n)) / np.sqrt(n) - 1.2 * np.eye(n)
    Ah = 0.5 * rs.normal(size=shape + (n, n)) / np.sqrt(n)
    Ah[..., :3, :, :] *= 4.0          # a few loops whose delay margin falls inside the delay range
    B, C, D = rs.normal(size=shape + (n, 1)), rs.normal(size=shape + (2, n)), rs.normal(size=shape + (2, 1))
    return A, Ah, B, C, D


def _same(got, want, rtol=1e-12):
    got, want = np.asarray(got, float), np.asarray(want, float)
    assert got.shape == want.shape
    np.testing.assert_array_equal(np.isfinite(got), np.isfinite(want))
    ok = np.isfinite(want)
    np.testing.assert_allclose(got[ok], want[ok], rtol=rtol, atol=1e-14)


def test_rows_equal_range_details():
    """70 systems in a (5, 14) batch, 6 delays: two rows of 4 per system (the last delay repeated), three
    blocks of rows (the last filled with copies). The norms, margins, crossing frequencies and the
    confirmation are range_details' own (every delay's norm depends on its system and that delay only);
    without norms, the same margins."""
    shape, H = (5, 14), 6
    assert H % ROW_DELAYS and 5 * 14 * 2 > 2 * ROW_BLOCK
    A, Ah, B, C, D = _systems(shape, 2, seed=0)
    delays = np.linspace(0.0, 1.5, H)
    got = range_rows(A, Ah, B, C, D, delays)
    want = range_details(A, Ah, B, C, D, delays)
    for g, w in zip(got[:3], want[:3]):
        _same(g, w)
    np.testing.assert_array_equal(np.asarray(got[4]), np.asarray(want[4]))
    m = np.asarray(want[1])
    assert (np.isfinite(m) & (m > 0) & (m < 1.5)).any() and np.isinf(m).any()   # both kinds of loop are compared
    g, m2, w2, ws, ok = range_rows(A, Ah, B, C, D, delays, norms=False)
    assert g is None and ws is None
    _same(m2, want[1])
    _same(w2, want[2])
    np.testing.assert_array_equal(np.asarray(ok), np.asarray(want[4]))


def test_one_program_for_every_batch_and_delay_count():
    """Batches of 1 and 70 systems, 3 or 21 delays, with and without norms: one compiled program."""
    A, Ah, B, C, D = _systems((70,), 2, seed=2)
    fn = _hinf_range._rows_batched
    before = fn._cache_size()
    a = range_rows(A[:1], Ah[:1], B[:1], C[:1], D[:1], np.linspace(0, 1, 21))
    range_rows(A, Ah, B, C, D, np.linspace(0, 1, 3))
    range_rows(A, Ah, B, C, D, np.linspace(0, 1, 4), norms=False)
    assert fn._cache_size() - before <= 1
    assert a[0].shape == (1, 21) and a[1].shape == (1,)


def test_traced_arguments_take_the_direct_path():
    """Under a trace (jax.jit of a caller) range_rows is range_details' program, not the row blocks."""
    A, Ah, B, C, D = _systems((2,), 2, seed=3)
    jaxpr = str(jax.make_jaxpr(lambda *x: range_rows(*x)[0])(A, Ah, B, C, D, np.linspace(0.0, 1.0, 5)))
    assert "_range_batched" in jaxpr and "_rows_batched" not in jaxpr
