"""core/gauss.py: SciPy's gaussian_filter1d(mode="nearest") in NumPy, bit for bit."""
import numpy as np
import pytest
from scipy.ndimage import gaussian_filter1d

from htd_refine.core.gauss import gaussian_filter1d_nearest


@pytest.mark.parametrize("sigma", [0.3, 1.0, 4.5, 9.0, 40.0])  # 40: a kernel longer than the signal
@pytest.mark.parametrize("shape,axis", [((50,), 0), ((37, 2), 0), ((5, 23), 1), ((1, 3), 0), ((30, 17, 3), 0)])
def test_equals_scipy_bit_for_bit(sigma, shape, axis):
    x = np.random.default_rng(0).normal(size=shape).cumsum(axis) * 100.0
    want = gaussian_filter1d(x, sigma, axis=axis, mode="nearest")
    got = gaussian_filter1d_nearest(x, sigma, axis=axis)
    assert got.shape == want.shape and got.dtype == np.float64
    np.testing.assert_array_equal(got, want)


def test_float32_input_is_filtered_in_float64():
    x = np.random.default_rng(1).normal(size=(40, 2)).astype(np.float32)
    np.testing.assert_array_equal(gaussian_filter1d_nearest(x, 3.0), gaussian_filter1d(x.astype(np.float64), 3.0,
                                                                                         axis=0, mode="nearest"))
