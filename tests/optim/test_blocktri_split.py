"""The two-ended block-tridiagonal factor (optim/blocktri_split.py): the one-ended solve to rounding, and the same
bits in one thread or two."""
import threading

import numpy as np
import pytest
import torch

from htd_refine.optim import blocktri_split
from htd_refine.optim.blocktri_cpu import CPUBlockTri

from .test_banded import dense, random_band

F64 = torch.float64


@pytest.fixture
def two_halves(monkeypatch):
    monkeypatch.setattr(blocktri_split, "MIN_FRAMES", 24)  # these short bands split too
    prev = blocktri_split.set_halves(2)
    yield
    blocktri_split.set_halves(prev)


def _routines(dtype):
    from htd_refine.core.openblas import routines

    R = routines(dtype)
    if R is None:
        pytest.skip("SciPy's OpenBLAS is not reachable through ctypes here")
    return R


def _one_ended(Hb):
    f = CPUBlockTri(Hb)
    f.split = None  # the one-ended factor of a band shorter than MIN_FRAMES
    return f


@pytest.mark.parametrize("T", [24, 25, 26, 40, 61])  # 25, 26: padding frames in the bottom half's first block
@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_split_solve_equals_serial_and_dense_solve(T, dtype, two_halves):
    """A random SPD band (JᵀJ over 4-frame windows): the split solve meets the one-ended and the dense float64
    solves to rounding, for two damping values on one factor object; with one thread (the halves in turn) it
    is the two threads' solve bit for bit."""
    _routines(dtype)
    Hb64 = random_band(T, n=4, seed=T)
    Hb = Hb64.numpy().astype(dtype)
    n = Hb.shape[-1]
    rhs = np.random.default_rng(T).standard_normal((T, n)).astype(dtype)
    split = CPUBlockTri(Hb)
    assert split.split is not None and split.split.m == split.G // 2
    serial = _one_ended(Hb)
    blocktri_split.set_halves(1)
    in_turn = CPUBlockTri(Hb)
    assert in_turn.split is not None
    tol = 1e-11 if dtype == np.float64 else 3e-5
    for mu in (0.3, 2.0):
        want = torch.linalg.solve(dense(Hb64) + mu * torch.eye(T * n, dtype=F64),
                                  torch.from_numpy(rhs.astype(np.float64)).reshape(-1)).reshape(T, n).numpy()
        serial.factor(mu)
        blocktri_split.set_halves(2)
        split.factor(mu)
        b = split.solve(rhs)
        blocktri_split.set_halves(1)
        in_turn.factor(mu)
        a, c = serial.solve(rhs), in_turn.solve(rhs)
        assert b.dtype == dtype and b.shape == (T, n)
        scale = np.abs(want).max()
        assert np.abs(b - want).max() / scale < tol
        assert np.abs(b - a).max() / scale < tol
        assert np.array_equal(b, c)
        for key in ("Lt", "Xt", "Lb", "Xb"):
            assert all(np.array_equal(x, y) for x, y in zip(getattr(split.split, key), getattr(in_turn.split, key)))
        assert np.array_equal(split.split.Lm, in_turn.split.Lm)


def test_one_thread_runs_the_halves_in_turn_in_this_thread(monkeypatch):
    """With one thread the split factor starts no thread: the halves run here, top first."""
    _routines(np.float64)
    monkeypatch.setattr(blocktri_split, "MIN_FRAMES", 24)
    started = []
    real = threading.Thread.start
    monkeypatch.setattr(threading.Thread, "start", lambda self: started.append(1) or real(self))
    blocktri_split.set_halves(1)
    order = []
    assert blocktri_split.in_two(lambda: order.append("top") or 1, lambda: order.append("bottom") or 2) == (1, 2)
    assert order == ["top", "bottom"]
    f = CPUBlockTri(random_band(40, n=3).numpy())
    f.factor(0.5)
    assert np.isfinite(f.solve(np.ones((40, 3)))).all()
    assert not started
    blocktri_split.set_halves(2)
    f.factor(0.5)
    assert started


def test_split_not_positive_definite_raises_and_a_larger_damping_factors(two_halves):
    _routines(np.float64)
    for halves in (2, 1):
        blocktri_split.set_halves(halves)
        for bad in (2, 13, 27):  # a pivot in the top half, at the separator, in the bottom half
            Hb = random_band(30, n=3).numpy()
            Hb[bad, 0] -= 1e3 * np.eye(3)
            f = CPUBlockTri(Hb)
            assert f.split is not None
            with pytest.raises(np.linalg.LinAlgError):
                f.factor(0.0)
            f.factor(1e4)
            assert np.isfinite(f.solve(np.ones((30, 3)))).all()


def test_split_by_length_whatever_the_thread_count(two_halves):
    """A short band: the one-ended factor; a long one: the split, with one thread too (so the thread count
    cannot change the answer)."""
    _routines(np.float64)
    short = random_band(blocktri_split.MIN_FRAMES - 1, n=3).numpy()
    assert CPUBlockTri(short).split is None
    assert CPUBlockTri(random_band(blocktri_split.MIN_FRAMES, n=3).numpy()).split is not None
    assert blocktri_split.set_halves(1) == 2 and blocktri_split.halves() == 1
    assert CPUBlockTri(random_band(40, n=3).numpy()).split is not None
    assert CPUBlockTri(short).split is None


def test_split_error_in_the_second_thread_reaches_the_caller():
    def boom():
        raise ValueError("bottom")

    with pytest.raises(ValueError, match="bottom"):
        blocktri_split.in_two(lambda: 1, boom)
    assert blocktri_split.in_two(lambda: 1, lambda: 2) == (1, 2)


@pytest.mark.parametrize("T", [7, 40, 41])
@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_serial_factor_through_ctypes_is_the_f2py_one_bit_for_bit(T, dtype):
    """One thread: the serial factor calls the same OpenBLAS routines in place (ctypes, less CPU): its L (lower
    triangles) and X blocks, and so every solve, equal SciPy's f2py wrappers' bit for bit."""
    _routines(dtype)
    Hb = random_band(T, n=4, seed=T).numpy().astype(dtype)
    rhs = np.random.default_rng(T).standard_normal((T, 4)).astype(dtype)
    a, b = CPUBlockTri(Hb), CPUBlockTri(Hb)
    a.split = b.split = None  # the one-ended factor (what a band shorter than MIN_FRAMES takes)
    a.factor(0.3)
    b._factor_f2py(0.3)
    assert len(a.Ls) == len(b.Ls) == a.G and len(a.Xs) == len(b.Xs) == a.G - 1
    assert all(np.array_equal(np.tril(x), y) for x, y in zip(a.Ls, b.Ls))
    assert all(np.array_equal(x, y) for x, y in zip(a.Xs, b.Xs))
    assert np.array_equal(a.solve(rhs), b.solve(rhs))
