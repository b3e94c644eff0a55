"""SciPy's OpenBLAS through ctypes (core/openblas.py): the f2py wrappers' results, bit for bit, GIL released."""
import threading
import time

import numpy as np
import pytest

from htd_refine.core.lapack import routines as f2py


def _R(dtype):
    from htd_refine.core.openblas import routines

    R = routines(dtype)
    if R is None:
        pytest.skip("SciPy's OpenBLAS is not reachable through ctypes here")
    return R


def _spd(n, dtype, seed=0):
    A = np.random.default_rng(seed).standard_normal((n, n))
    return np.asfortranarray((A @ A.T + n * np.eye(n)).astype(dtype))


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_in_place_routines_equal_the_f2py_wrappers(dtype):
    R = _R(dtype)
    blas, lapack = f2py()
    p = "s" if dtype == np.float32 else "d"
    S = _spd(12, dtype)
    L, info = getattr(lapack, p + "potrf")(S.copy(order="F"), lower=1, clean=1)
    mine = S.copy(order="F")
    assert info == 0 and R.potrf_lower(mine, 12) == 0
    assert np.array_equal(np.tril(mine), L)
    B = np.asfortranarray(np.random.default_rng(1).standard_normal((12, 12)).astype(dtype))
    want = getattr(blas, p + "trsm")(1.0, L[4:, 4:], B[4:, 4:9], lower=1)
    got = B.copy(order="F")
    R.trsm_lower(mine, 4, got, 4, 4, 8, 5)
    assert np.array_equal(got[4:, 4:9], want) and np.array_equal(got[:, :4], B[:, :4])
    C = _spd(6, dtype, 2)
    want = getattr(blas, p + "syrk")(-1.0, B[3:8, :6], beta=1.0, c=C.copy(order="F"), trans=1, lower=1)
    got = C.copy(order="F")
    R.syrk_lower_t(-1.0, B, 3, 5, 6, got)
    assert np.array_equal(np.tril(got), np.tril(want))
    x = np.random.default_rng(3).standard_normal(12).astype(dtype)
    for trans in (False, True):
        want = getattr(blas, p + "trsv")(L, x, lower=1, trans=int(trans))
        got = x.copy()
        R.trsv_lower(mine, got, trans=trans)
        assert np.array_equal(got, want)
    with pytest.raises(ValueError):
        R.trsv_lower(mine, x[:5])
    A = np.asfortranarray(B[:, :7])  # 12 x 7
    for trans, (xs, ys) in ((False, (7, 12)), (True, (12, 7))):
        v, y = x[:xs].copy(), np.arange(ys, dtype=dtype)
        want = (-2.0 * ((A.T if trans else A).astype(np.float64) @ v) + 0.5 * y).astype(dtype)
        R.gemv(-2.0, A, v, 0.5, y, trans=trans)
        assert np.allclose(y, want, rtol=1e-5 if dtype == np.float32 else 1e-12, atol=1e-5)


def test_calls_release_the_gil():
    """A Python thread keeps running while the main thread is inside OpenBLAS (the f2py wrappers block it)."""
    R = _R(np.float64)
    S = _spd(600, np.float64)
    ticks = [0]
    stop = threading.Event()

    def spin():
        while not stop.is_set():
            ticks[0] += 1

    th = threading.Thread(target=spin)
    th.start()
    try:
        time.sleep(0.01)
        for _ in range(5):
            a = S.copy(order="F")
            before = ticks[0]
            R.potrf_lower(a, 600)
            during = ticks[0] - before
            if during > 0:
                break
    finally:
        stop.set()
        th.join()
    assert during > 0
