"""Streaming refinement on a small synthetic walk: exact latency, pinned seams, closeness to offline, the CLI."""
import json

import numpy as np
import pytest
import torch

from htd_refine.body import SkeletonBody, pose_sequence
from htd_refine.cues.cues import Cues
from htd_refine.metrics import jitter
from htd_refine.optim import RefineConfig, SolverConfig, StreamingConfig, refine
from htd_refine.optim.stream_replay import replay, sequence_frames
from htd_refine.optim.streaming import StreamingRefiner
from htd_refine.sequence import MotionSequence

FPS = 30.0


def _walk(T=120, seed=0):
    """A noisy synthetic walk (init) seen by a static camera, with exact cues from the clean walk."""
    from htd_refine.bench.retarget import gt_from_params, synthetic_walk_params
    from htd_refine.conventions import project, world_to_camera

    rng = np.random.default_rng(seed)
    body = SkeletonBody("smplx")
    gt = gt_from_params(body, *synthetic_walk_params(T, FPS, rng), fps=FPS)
    R = np.tile(np.diag([1.0, -1.0, -1.0]), (T, 1, 1)).astype(np.float32)
    t = (-np.einsum("tij,j->ti", R, np.array([0.0, 1.2, 6.0]))).astype(np.float32)
    K = np.array([[1500.0, 0, 960], [0, 1500, 540], [0, 0, 1]], np.float32)
    cam = world_to_camera(torch.as_tensor(gt.coco17, dtype=torch.float64), torch.as_tensor(R, dtype=torch.float64),
                          torch.as_tensor(t, dtype=torch.float64)).numpy()
    kp = project(torch.as_tensor(cam), torch.as_tensor(K, dtype=torch.float64)).numpy()
    vel = np.zeros_like(cam)
    vel[1:] = (cam[1:] - cam[:-1]) * FPS
    acc = np.zeros_like(cam)
    acc[1:-1] = (cam[2:] - 2 * cam[1:-1] + cam[:-2]) * FPS**2
    seq = MotionSequence(global_orient=(gt.global_orient + rng.normal(0, 0.03, (T, 3))).astype(np.float32),
                         body_pose=(gt.body_pose + rng.normal(0, 0.03, gt.body_pose.shape)).astype(np.float32),
                         transl=(gt.transl + rng.normal(0, 0.02, (T, 3))).astype(np.float32), R_w2c=R, t_w2c=t, K=K,
                         fps=FPS, family="smplx", kp2d=kp.astype(np.float32), kp2d_conf=np.ones((T, 17), np.float32),
                         meta={"source": "synthetic walk"})
    cues = Cues(kp2d=kp.astype(np.float32), kp2d_conf=np.ones((T, 17), np.float32), vel=vel.astype(np.float32),
                acc=acc.astype(np.float32), fps=FPS)
    return seq, cues, body, gt


@pytest.fixture(scope="module")
def walk():
    return _walk()


@pytest.fixture(scope="module")
def streamed(walk):
    # module fixtures run before conftest's per-test one-thread fixture: set it here (2 threads on a
    # busy 2-core machine were ~20x slower)
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        seq, cues, body, _ = walk
        return replay(seq, body, cues, RefineConfig(solver=SolverConfig(method="lm"), progress=False), latency_s=0.5)
    finally:
        torch.set_num_threads(n)


def test_latency_is_exactly_the_configured_one(walk):
    seq, cues, body, _ = walk
    sr = StreamingRefiner(body, FPS, latency_s=0.5, config=RefineConfig(solver=SolverConfig(method="lm"),
                                                                        progress=False, postproc=False),
                          cues="given", betas=seq.betas, family=seq.family)
    D = sr.latency_frames
    assert D == 15
    got = []
    for i, f in enumerate(sequence_frames(seq, cues)):
        out = sr.push(f)
        if i < D:
            assert out == []
        else:  # frame i - D comes out of the push of frame i, never earlier or later
            assert [o["frame"] for o in out] == [i - D]
        got += out
    tail = sr.flush()
    assert [o["frame"] for o in tail] == list(range(seq.num_frames - D, seq.num_frames))
    assert all(np.isfinite(o["body_pose"]).all() for o in got + tail)
    assert sr.stats.seams == list(range(0, seq.num_frames - D, sr.hop)) + [seq.num_frames - D]


def test_fixed_frames_are_held_exactly_by_each_solver(walk):
    seq, cues, body, _ = walk
    s, c = (
        seq.replace(
            **{
                k: getattr(seq, k)[:40]
                for k in ("global_orient", "body_pose", "transl", "R_w2c", "t_w2c", "K", "kp2d", "kp2d_conf")
            }
        ),
        Cues(**{k: getattr(cues, k)[:40] for k in ("kp2d", "kp2d_conf", "vel", "acc")}, fps=FPS),
    )
    for solver, iters in (("adam", 30), ("lm", 1)):
        res = refine(s, body, c, RefineConfig(solver=SolverConfig(method=solver, iters=iters),
                                              streaming=StreamingConfig(fixed_frames=6), progress=False))
        for k in ("global_orient", "body_pose", "transl"):
            a, b = getattr(res.sequence, k), getattr(s, k)
            assert np.array_equal(a[:6], b[:6]), (solver, k)
            assert not np.allclose(a[6:], b[6:]), (solver, k)  # the others did move


def test_stream_is_close_to_offline_and_seams_add_no_jitter(walk, streamed):
    seq, cues, body, gt = walk
    out, sr = streamed
    off = refine(seq, body, cues, RefineConfig(solver=SolverConfig(method="lm"), progress=False))
    js = pose_sequence(body, out).joints.double().numpy()
    jo = pose_sequence(body, off.sequence).joints.double().numpy()
    ji = pose_sequence(body, seq).joints.double().numpy()
    err = lambda j: np.linalg.norm(j - gt.joints, axis=-1).mean()  # noqa: E731
    assert err(js) < 0.7 * err(ji)  # streaming refines
    assert err(js) < 1.1 * err(jo) + 2e-3  # and about as well as offline (within 10 % or 2 mm)
    per = jitter(js, FPS, per_frame=True)  # per[u]: frames u..u+3
    seams = [s for s in sr.stats.seams[1:]]
    at_seam = np.zeros(len(per), bool)
    for s in seams:  # third differences that straddle the seam between frames s-1 and s
        at_seam[max(0, s - 3):s] = True
    assert per[at_seam].mean() <= 1.1 * per[~at_seam].mean(), (per[at_seam].mean(), per[~at_seam].mean())
    assert jitter(js, FPS) < 0.2 * jitter(ji, FPS)


def test_refine_stream_cli(tmp_path, walk, capsys):
    from htd_refine.cli import main
    from htd_refine.io.npz import save_sequence_npz

    seq, _, _, _ = walk
    src = tmp_path / "walk.npz"
    save_sequence_npz(
        src,
        seq.replace(
            **{
                k: getattr(seq, k)[:50]
                for k in ("global_orient", "body_pose", "transl", "R_w2c", "t_w2c", "K", "kp2d", "kp2d_conf")
            }
        ),
    )
    out, rep = tmp_path / "out.npz", tmp_path / "rep.json"
    assert main(["refine", str(src), "-o", str(out), "--stream", "--latency", "0.5", "--cues", "none",
                 "--report", str(rep), "--quiet"]) == 0
    r = json.loads(rep.read_text())
    assert r["solver"]["latency_frames"] == 15 and r["frames"] == 50
    with np.load(out) as z:
        assert z["joints_world"].shape[0] == 50 and np.isfinite(z["joints_world"]).all()


def test_refine_stream_cli_default_cues_runs_the_shipped_pva_net(tmp_path, walk, capsys):
    """``refine --stream`` with its default options (``--cues auto``): PVA-Net from each window's own initialisation."""
    from htd_refine.cli import main
    from htd_refine.io.npz import save_sequence_npz

    seq, _, _, _ = walk
    n = 60
    src = tmp_path / "walk.npz"
    save_sequence_npz(
        src,
        seq.replace(
            **{
                k: getattr(seq, k)[:n]
                for k in ("global_orient", "body_pose", "transl", "R_w2c", "t_w2c", "K", "kp2d", "kp2d_conf")
            }
        ),
    )
    out, rep = tmp_path / "out.npz", tmp_path / "rep.json"
    assert (
        main(["refine", str(src), "-o", str(out), "--stream", "--latency", "0.5", "--report", str(rep), "--quiet"]) == 0
    )
    assert "cues: pva" in capsys.readouterr().out
    r = json.loads(rep.read_text())
    assert r["solver"]["latency_frames"] == 15 and r["solver"]["pva_wall_s_total"] > 0
    with np.load(out) as z:
        assert z["joints_world"].shape[0] == n and np.isfinite(z["joints_world"]).all()


def test_stream_pva_init_stream_is_each_frames_unscaled_initialisation(walk):
    """The init joints the streamed PVA-Net reads are the offline ones (FK of the input, its raw camera)."""
    from htd_refine.cues.predict import init_joints_from_sequence

    seq, _, body, _ = walk
    s = seq.replace(**{k: getattr(seq, k)[:40] for k in ("global_orient", "body_pose", "transl", "R_w2c", "t_w2c", "K",
                                                            "kp2d", "kp2d_conf")})
    sr = StreamingRefiner(body, FPS, latency_s=0.5, config=RefineConfig(solver=SolverConfig(method="lm"),
                                                                        progress=False, postproc=False),
                          cues="pva", betas=s.betas, family=s.family)
    for f in sequence_frames(s):
        sr.push(f)
    sr._scale = 1.2  # frames pushed from now on are rescaled; the init stream must still see the input
    extra = {k: np.asarray(getattr(s, k))[-1] for k in ("global_orient", "body_pose", "transl", "R_w2c", "t_w2c", "K")}
    sr.push(dict(extra, kp2d=s.kp2d[-1], kp2d_conf=s.kp2d_conf[-1]))
    want = init_joints_from_sequence(s, body)
    got = sr._init_joints(sr._base, 40)
    np.testing.assert_allclose(got[-1], want[-1], atol=1e-4)
    np.testing.assert_allclose(got[:-1], want[sr._base:], atol=1e-4)
