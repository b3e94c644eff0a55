"""The refit's tilt cut (issue 21, round 7, ``ContactEnergyConfig.refit_tilt_clamp_deg``: :func:`clamp_tilt`)."""
import numpy as np

from htd_refine.metrics.feet import Ground
from htd_refine.optim.ground import clamp_tilt


def _feet_on(tilt_deg: float, T: int = 80, noise: float = 0.0):
    """(feet (T,4,3) with the lower points on a plane tilted about z through y = 0.1 m at x = 0, planted (T,2),
    the plane's :class:`Ground`): a walk along x, heels 2 cm above the toes."""
    rng = np.random.default_rng(0)
    a = np.radians(tilt_deg)
    x = np.linspace(-1.0, 1.0, T)
    feet = np.zeros((T, 4, 3))
    for k, dz in enumerate((0.1, 0.1, -0.1, -0.1)):
        feet[:, k, 0] = x
        feet[:, k, 2] = dz
        feet[:, k, 1] = 0.1 + np.tan(a) * x + (0.02 if k % 2 else 0.0) + noise * rng.standard_normal(T)
    n = np.array([-np.sin(a), np.cos(a), 0.0])
    return feet, np.ones((T, 2), bool), Ground(0.1 * np.cos(a), tuple(n), "plane fit to planted feet", 2 * T, 0.0)


def test_a_tilt_below_the_limit_is_kept():
    feet, planted, g = _feet_on(2.0)
    assert clamp_tilt(g, feet, planted, 3.0) is g


def test_a_steeper_fit_is_cut_to_the_limit_in_its_own_vertical_plane():
    feet, planted, g = _feet_on(6.0, noise=0.002)
    out = clamp_tilt(g, feet, planted, 3.0)
    assert abs(out.tilt_deg() - 3.0) < 1e-9, out
    assert abs(out.normal[2]) < 1e-12 and out.normal[0] < 0 < out.normal[1]  # turned towards up, same side
    h = out.heights(feet[:, ::2])  # the toes (the lower points)
    assert abs(np.median(h)) < 1e-3  # the height is the planted points' median along the new normal
    assert out.points == 2 * feet.shape[0] and "tilt cut" in out.method
    # the cut plane leaves the points a residual tilt: the ends of the 2 m walk ~3 deg worth (±5 cm) off it
    assert 0.04 < np.abs(h).max() < 0.07, np.abs(h).max()
