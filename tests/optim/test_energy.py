"""Each energy term on tiny sequences with values known by hand."""
import pytest
import torch

from htd_refine.optim.energy import (
    CueTensors,
    EnergyWeights,
    energy_acc,
    energy_jerk,
    energy_kp2d,
    energy_reg,
    energy_vel,
    total_energy,
)

FPS = 30.0
T, J = 12, 3
t = torch.arange(T, dtype=torch.float64)[:, None, None] / FPS


def const_velocity(v=(0.5, -0.2, 0.1)):
    return torch.tensor([[0.0, 0.0, 3.0], [0.1, 0.2, 3.5], [-0.3, 0.1, 4.0]], dtype=torch.float64)[
        None
    ] + t * torch.tensor(v, dtype=torch.float64)


def test_velocity_term_zero_on_matching_and_known_offset():
    X = const_velocity()
    v = torch.tensor([0.5, -0.2, 0.1], dtype=torch.float64).expand(T, J, 3).clone()
    v[0] = 123.0  # frame 0 has no velocity and must be ignored
    assert energy_vel(X, v, FPS) < 1e-20
    # each joint off by (0.1, 0, 0) m/s: Σ_j ‖r‖² = 3 · 0.01 per frame
    assert energy_vel(X, v + torch.tensor([0.1, 0, 0], dtype=torch.float64), FPS) == pytest.approx(0.03)
    conf = torch.zeros(T, J, dtype=torch.float64)
    conf[:, 0] = 1.0
    assert energy_vel(X, v + torch.tensor([0.1, 0, 0], dtype=torch.float64), FPS, conf) == pytest.approx(0.01)


def test_constant_velocity_has_zero_acceleration():
    X = const_velocity()
    a = torch.zeros(T, J, 3, dtype=torch.float64)
    a[[0, -1]] = 50.0  # invalid frames ignored
    assert energy_acc(X, a, FPS) < 1e-18


def test_acceleration_term_known_value():
    g = torch.tensor([0.0, 9.81, 0.0], dtype=torch.float64)
    X = 0.5 * g * t**2 + torch.zeros(1, J, 3, dtype=torch.float64)
    a = torch.zeros(T, J, 3, dtype=torch.float64)
    assert energy_acc(X, a, FPS) == pytest.approx(J * 9.81**2, rel=1e-6)
    assert energy_acc(X, a + g, FPS) < 1e-12


def test_jerk_zero_on_quadratic_known_on_cubic():
    X = (1 + 2 * t + 3 * t**2).expand(T, J, 3)
    assert energy_jerk(X) < 1e-20
    frames = torch.arange(T, dtype=torch.float64)[:, None, None].expand(T, J, 3)
    # third difference of n³ is 6 per coordinate (no fps factor): Σ_j ‖·‖² = J · 3 · 36
    assert energy_jerk(frames**3) == pytest.approx(J * 3 * 36.0)


def test_projection_term():
    X = torch.tensor([[[0.1, -0.2, 2.0]]], dtype=torch.float64).expand(4, 1, 3)
    K = torch.tensor([[500.0, 0, 320], [0, 500.0, 240], [0, 0, 1]], dtype=torch.float64).expand(4, 3, 3)
    uv = torch.tensor([[[345.0, 190.0]]], dtype=torch.float64).expand(4, 1, 2)  # 500·0.1/2+320, 500·(−0.2)/2+240
    assert energy_kp2d(X, K, uv) < 1e-20
    # 3 px off at f = 500 px is 6 reference pixels (f_ref = 1000 px): 36 per frame
    off = uv + torch.tensor([3.0, 0.0], dtype=torch.float64)
    assert energy_kp2d(X, K, off) == pytest.approx(36.0)
    assert energy_kp2d(X, K, off, torch.full((4, 1), 0.5, dtype=torch.float64)) == pytest.approx(18.0)
    assert energy_kp2d(X, K[0], off) == pytest.approx(36.0)  # one K for all frames


def test_reg_zero_at_init_and_known_value():
    p = {"body_pose": torch.randn(T, 69), "global_orient": torch.randn(T, 3), "transl": torch.randn(T, 3)}
    assert energy_reg(p, p) == 0
    q = dict(p, transl=p["transl"] + torch.tensor([0.01, 0.0, 0.0]))
    assert float(energy_reg(q, p)) == pytest.approx(1e-4, rel=1e-4)


def test_total_energy_weights_and_missing_cues():
    X = const_velocity()
    p = {"body_pose": torch.zeros(T, 63, dtype=torch.float64), "global_orient": torch.zeros(T, 3, dtype=torch.float64),
         "transl": torch.zeros(T, 3, dtype=torch.float64)}
    R = torch.eye(3, dtype=torch.float64).expand(T, 3, 3)
    tt = torch.zeros(T, 3, dtype=torch.float64)
    K = torch.tensor([[1000.0, 0, 960], [0, 1000.0, 540], [0, 0, 1]], dtype=torch.float64).expand(T, 3, 3)
    v = torch.tensor([0.6, -0.2, 0.1], dtype=torch.float64).expand(T, J, 3)
    cues = CueTensors(vel=v)
    total, terms = total_energy(X, p, p, R, tt, K, FPS, cues)
    assert set(terms) == {"vel", "jerk", "reg"}  # no kp2d / acc cues, no terms
    assert float(terms["vel"]) == pytest.approx(0.03)
    w = EnergyWeights(vel=2.0, jerk=0.0)
    total, terms = total_energy(X, p, p, R, tt, K, FPS, cues, w)
    assert "jerk" not in terms and float(total) == pytest.approx(0.06)
    assert EnergyWeights().as_dict() == {"kp2d": 1.0, "vel": 1.0, "acc": 0.1, "jerk": 1e4, "reg": 1e4}


def test_moving_camera_velocity_is_camera_space():
    """A point fixed in the world seen from a translating camera has camera-space velocity −v_cam."""
    X = torch.tensor([[[0.0, 0.0, 5.0]]], dtype=torch.float64).expand(T, 1, 3)
    from htd_refine.conventions import world_to_camera

    R = torch.eye(3, dtype=torch.float64).expand(T, 3, 3)
    tt = -(t[:, 0] * torch.tensor([1.0, 0, 0], dtype=torch.float64))  # camera centre moves +x at 1 m/s
    Xc = world_to_camera(X, R, tt)
    v = torch.tensor([-1.0, 0, 0], dtype=torch.float64).expand(T, 1, 3)
    assert energy_vel(Xc, v, FPS) < 1e-20


def test_jerk_point_sets():
    from htd_refine.body.skeleton import SkeletonBody
    from htd_refine.optim.energy import jerk_points

    body = SkeletonBody("smpl")
    Tn = 6
    o = body(torch.zeros(Tn, 3), torch.randn(Tn, 69) * 0.1, torch.zeros(Tn, 3))
    assert jerk_points(o, "all").shape == (Tn, 28, 3)
    assert jerk_points(o, "all+coco17").shape == (Tn, 45, 3)
    assert torch.equal(jerk_points(o, "coco17"), o.coco17)
    with pytest.raises(ValueError, match="jerk_points"):
        jerk_points(o, "hands")
    # total_energy takes jerk on the given points, not on the cue joints
    p = {"body_pose": torch.zeros(Tn, 69), "global_orient": torch.zeros(Tn, 3), "transl": torch.zeros(Tn, 3)}
    R, tt = torch.eye(3).expand(Tn, 3, 3), torch.zeros(Tn, 3)
    K = torch.eye(3).expand(Tn, 3, 3)
    X = torch.zeros(Tn, 17, 3)
    cubic = (torch.arange(Tn, dtype=torch.float32) ** 3)[:, None, None].expand(Tn, 2, 3)
    _, terms = total_energy(X, p, p, R, tt, K, FPS, CueTensors(), jerk_world=cubic)
    assert float(terms["jerk"]) == pytest.approx(2 * 3 * 36.0)
    _, terms = total_energy(X, p, p, R, tt, K, FPS, CueTensors())
    assert float(terms["jerk"]) == 0.0
