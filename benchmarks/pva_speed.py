"""PVA-Net inference speed (frames per second), CPU by default.

    PYTHONPATH=src python benchmarks/pva_speed.py [--threads 2] [--frames 1000] [--skip-vitl] [--clock wall|cpu]

Rows: the default keypoint model on one 1,000-frame sequence, the shipped model (network
forward on the whole sequence, and end to end through ``predict_from_keypoints``: box,
features, init-stream features, sliding windows, blending), and the image model (tiny and
ViT-L backbone configs at 256x192, few frames: report only).
"""

from __future__ import annotations

import argparse
import time

import torch

from htd_refine.cues.pva import PVANet, PVANetConfig, count_parameters

#: the clock of :func:`_time` (``--clock cpu``: process CPU seconds, for a loaded machine)
CLOCK = {"fn": time.perf_counter}


def _time(fn, repeats: int) -> float:
    fn()  # warm-up (allocations, kernel selection)
    best = float("inf")
    clock = CLOCK["fn"]
    for _ in range(repeats):
        t0 = clock()
        fn()
        best = min(best, clock() - t0)
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--frames", type=int, default=1000)
    ap.add_argument("--image-frames", type=int, default=8)
    ap.add_argument("--vitl-frames", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--skip-vitl", action="store_true")
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--model", default=None, help="a PVA-Net model file to time instead of the shipped one")
    ap.add_argument("--clock", default="wall", choices=("wall", "cpu"),
                    help="cpu: process CPU seconds (frames per CPU-second) when other jobs share the machine")
    args = ap.parse_args()
    if args.clock == "cpu":
        CLOCK["fn"] = time.process_time
    torch.set_num_threads(args.threads)
    dev = torch.device(args.device)
    rows = []

    with torch.inference_mode():
        m = PVANet(PVANetConfig()).to(dev).eval()
        L = args.frames
        b = {"kp_feat": torch.randn(1, L, 17, 4, device=dev), "kp_conf": torch.rand(1, L, 17, device=dev)}
        t = _time(lambda: m(b), args.repeats)
        rows.append(("keypoint (default cfg)", count_parameters(m), f"1x{L}", t, L / t))
        from htd_refine.cues.predict import shipped_model_path

        mpath = args.model or shipped_model_path()
        if __import__("pathlib").Path(mpath).exists():
            from htd_refine.cues.pva import load_model

            ms, _ = load_model(mpath, map_location=dev)
            ms.eval()
            bs = dict(b)
            if ms.config.init_feat_dim:
                bs["init_feat"] = torch.randn(1, L, 17, ms.config.init_feat_dim, device=dev)
            if getattr(ms.config, "cam_feat_dim", 0):
                bs["cam_feat"] = torch.randn(1, L, ms.config.cam_feat_dim, device=dev)
            t = _time(lambda: ms(bs), args.repeats)
            rows.append(
                (
                    "keypoint (shipped)" if args.model is None else "keypoint (--model)",
                    count_parameters(ms),
                    f"1x{L}",
                    t,
                    L / t,
                )
            )
            import numpy as np

            from htd_refine.cues.predict import predict_from_keypoints

            rng = np.random.default_rng(0)
            kp = (rng.random((L, 17, 2)) * [400, 800] + [300, 500]).astype(np.float32)
            init = np.concatenate([rng.normal(0, 0.3, (L, 17, 2)), 4 + rng.normal(0, 0.1, (L, 17, 1))], -1)
            K = np.array([[1500, 0, 540], [0, 1500, 960], [0, 0, 1.0]])
            conf = np.full((L, 17), 0.9, np.float32)
            from scipy.spatial.transform import Rotation

            R = Rotation.from_rotvec(np.cumsum(rng.normal(0, 0.005, (L, 3)), 0)).as_matrix()  # a hand-held camera
            tc = np.cumsum(rng.normal(0, 0.003, (L, 3)), 0)
            for fps in (30.0, 60.0):
                t = _time(
                    lambda: predict_from_keypoints(
                        kp, conf, K, fps, model_path=mpath, device=str(dev), init_joints_cam=init, R_w2c=R, t_w2c=tc
                    ),
                    args.repeats,
                )
                rows.append(
                    (
                        f"{'shipped' if args.model is None else 'model'}, predict @{fps:g}fps",
                        count_parameters(ms),
                        f"1x{L}",
                        t,
                        L / t,
                    )
                )

            from htd_refine.cues.gate import gate_cues  # refine --cue-gate: the gates' extra cost

            cues = predict_from_keypoints(kp, conf, K, 30.0, model_path=mpath, device=str(dev), init_joints_cam=init,
                                          R_w2c=R, t_w2c=tc)
            t = _time(
                lambda: predict_from_keypoints(
                    kp, conf, K, 30.0, model_path=mpath, device=str(dev), init_joints_cam=init, R_w2c=R, t_w2c=tc
                ),
                args.repeats,
            )
            for gate in ("consistent", "calibrated", "adaptive", "camera"):  # consistent: the default since round 5
                t_gate = _time(lambda g=gate: gate_cues(cues, g, init, R, tc, 30.0, kp2d_conf=conf), args.repeats)
                rows.append((f"  + {gate} gate", 0, f"1x{L}", t + t_gate, L / (t + t_gate)))

        sizes = [("tiny", args.image_frames)] + ([] if args.skip_vitl else [("vit-l", args.vitl_frames)])
        for size, n in sizes:
            mi = PVANet(PVANetConfig.vitpose(size)).to(dev).eval()
            bi = {"images": torch.randn(1, n, 3, 256, 192, device=dev)}
            t = _time(lambda m=mi: m(bi), 1 if size == "vit-l" else args.repeats)
            rows.append((f"image {size} 256x192", count_parameters(mi), f"1x{n}", t, n / t))
            del mi

    import os

    print(f"PVA-Net speed, device={dev}, threads={args.threads}, torch {torch.__version__}, clock {args.clock}, "
          f"load {os.getloadavg()[0]:.1f}")
    print(f"{'model':<24}{'params':>14}{'input':>10}{'seconds':>10}{'fps':>12}")
    for name, p, inp, t, fps in rows:
        print(f"{name:<24}{p:>14,}{inp:>10}{t:>10.3f}{fps:>12.1f}")


if __name__ == "__main__":
    main()
