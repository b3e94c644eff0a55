"""optim/scale_skate: planted feet slide in the world under a wrong layout scale, and scale_check uses it."""
from dataclasses import dataclass, field

import numpy as np

from htd_refine.optim import RefineConfig, ScaleConfig
from htd_refine.optim.guard import skate_applies
from htd_refine.optim.scale_check import AGREED_METHOD, SKATE_MIN_GAIN, check_scale
from htd_refine.optim.scale_skate import planted_feet_speed, planted_windows


def _walk(T=45, fps=30.0, speed=1.2):
    """A pelvis walking along x at ``speed`` m/s; each foot (toe, heel) planted in the world for half a stride
    (0.5 s) while the other swings 10 cm up and forward."""
    t = np.arange(T) / fps
    pelvis = np.stack([speed * t, np.full(T, 0.9), np.zeros(T)], -1)
    feet = np.zeros((T, 4, 3))
    stride = 0.5  # s per step
    for side, phase in ((0, 0.0), (1, stride)):
        for i, ti in enumerate(t):
            k = np.floor((ti + phase) / (2 * stride))
            u = (ti + phase) / (2 * stride) - k  # 0..1 through this foot's stride
            plant_x = speed * (2 * stride) * k - phase * speed + 0.3
            if u < 0.5:  # planted
                x, y = plant_x, 0.0
            else:  # swing to the next plant
                x, y = plant_x + speed * 2 * stride * (u - 0.5) * 2, 0.1 * np.sin(np.pi * (u - 0.5) * 2)
            z = 0.1 if side == 0 else -0.1
            feet[i, 2 * side] = (x + 0.1, y, z)  # toe
            feet[i, 2 * side + 1] = (x - 0.1, y, z)  # heel
    return pelvis, feet, fps


def _rescaled(pelvis, feet, s, c0=np.array([0.0, 1.5, -4.0])):
    """The motion under a layout scale s about a camera at c0: the pelvis moves, the limbs stay metric."""
    p = c0 + s * (pelvis - c0)
    return p, feet + (p - pelvis)[:, None]


def test_planted_feet_are_still_only_under_the_right_scale():
    pelvis, feet, fps = _walk()
    # the right scale leaves only the windows that take in a foot's lift-off or touch-down (its first and last
    # swing frames are still within 3 cm of the floor)
    speeds = [planted_feet_speed(*_rescaled(pelvis, feet, s), fps) for s in (1.0, 1.15, 1.3, 0.7)]
    assert speeds[0] < 0.12
    assert speeds[1] > speeds[0] + 0.1 and speeds[2] > speeds[1] + 0.1  # 15 % of 1.2 m/s drags a foot by 0.18 m/s
    assert speeds[3] > speeds[0] + 0.2  # ×0.7: 0.36 m/s


def test_what_is_planted_does_not_depend_on_the_scale():
    pelvis, feet, _ = _walk()
    w = planted_windows(pelvis, feet)
    assert w.any() and not w.all()
    for s in (0.6, 1.4):
        assert np.array_equal(planted_windows(*_rescaled(pelvis, feet, s)), w)


def test_no_planted_window_gives_nan():
    pelvis, feet, fps = _walk(T=4)
    assert np.isnan(planted_feet_speed(pelvis, feet, fps))


@dataclass
class _Seq:
    travel_m: float
    T: int = 45
    fps: float = 30.0
    R_w2c: np.ndarray = field(init=False)
    t_w2c: np.ndarray = field(init=False)

    def __post_init__(self):
        self.R_w2c = np.broadcast_to(np.eye(3), (self.T, 3, 3)).copy()
        C = np.zeros((self.T, 3))
        C[:, 0] = np.linspace(0.0, self.travel_m, self.T)
        self.t_w2c = -C  # R = I: t = −C

    @property
    def num_frames(self):
        return self.T


@dataclass
class _Res:
    scale: float
    speed: float
    energy: float = 1.0
    scale_info: dict = field(default_factory=lambda: {"method": AGREED_METHOD})

    def __post_init__(self):
        self.final_before_postproc = {"total": self.energy}
        self.sequence = self  # what sequence_feet_speed is given (patched below)


def _refine_giving(speed):
    calls = []

    def refine(seq, body, cues, cfg):
        calls.append(cfg)
        assert not cfg.scale.calibration  # the second solve is the unscaled one
        return _Res(1.0, speed, scale_info={"reason": "disabled"})

    return refine, calls


CFG = RefineConfig(progress=False)


def test_moving_camera_drops_a_scale_whose_unscaled_feet_slide_clearly_less(speeds):
    refine, calls = _refine_giving(0.3 * (1.0 - SKATE_MIN_GAIN) * 0.9)
    res, info = check_scale(_Seq(2.0), object(), None, CFG, _Res(1.2, 0.3), refine, skate=True)
    assert res.scale == 1.0 and not info["kept"] and len(calls) == 1
    assert info["feet_speed_scaled_mps"] == 0.3
    assert "planted feet" in res.scale_info["reason"]  # the report says why the scale is gone


def test_moving_camera_keeps_a_scale_when_the_feet_slide_about_the_same(speeds):
    refine, calls = _refine_giving(0.3 * (1.0 - SKATE_MIN_GAIN) * 1.1)
    res, info = check_scale(_Seq(2.0), object(), None, CFG, _Res(1.2, 0.3), refine, skate=True)
    assert res.scale == 1.2 and info["kept"] and len(calls) == 1


def test_only_a_short_clip_on_a_moving_camera_is_judged_by_its_feet():
    off = RefineConfig(progress=False, scale=ScaleConfig(skate_check=False))
    assert skate_applies(_Seq(2.0), CFG)
    assert not skate_applies(_Seq(0.01), CFG)  # a tripod: a rescale moves no camera
    assert not skate_applies(_Seq(2.0, T=150), CFG)  # 5 s: judged as before
    assert not skate_applies(_Seq(2.0), off)


def test_without_the_feet_check_an_agreed_scale_is_kept_without_a_second_solve(speeds):
    refine, calls = _refine_giving(0.0)  # the unscaled solve's feet would be perfectly still
    off = RefineConfig(progress=False, scale=ScaleConfig(skate_check=False))
    for skate, cfg in ((False, CFG), (True, off)):
        res, info = check_scale(_Seq(2.0), object(), None, cfg, _Res(1.2, 0.3), refine, skate=skate)
        assert res.scale == 1.2 and info["kept"] and info["skipped"]
    assert not calls
