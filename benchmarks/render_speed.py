"""Speed of ``htd-refine render`` on the real GVHMR demo videos (720x1280 portrait phone videos, 30 fps).

    python benchmarks/render_speed.py [--demos 1 2] [--presets veryfast ultrafast] [--scales 1 0.5] [--iters 50]

For each demo: refine the GVHMR output (a few iterations: the motion's quality does not change
the drawing cost), then render it over the video at each x264 preset and scale, and print
frames/s (wall), CPU ms per frame (all threads: decoder, drawing, encoder), the drawing
thread's CPU per stage and the CPU of the thread that feeds the encoder (x264's worker threads
make up most of the rest). Skips (exit 0) without ../shared/data. On a busy machine wall times are upper
bounds; the CPU time per frame is what the renderer costs.
"""
from __future__ import annotations

import argparse
import os
import platform
import sys
import tempfile
import warnings
from pathlib import Path


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--demos", nargs="+", default=["1", "2"])
    ap.add_argument("--presets", nargs="+", default=["veryfast", "ultrafast"])
    ap.add_argument("--scales", nargs="+", type=float, default=[1.0, 0.5])
    ap.add_argument("--iters", type=int, default=50)
    args = ap.parse_args()

    import torch

    from htd_refine.cli import main as cli
    from htd_refine.commands.render import load_motions
    from htd_refine.data import data_dir, missing_message
    from htd_refine.io.readers import read_input
    from htd_refine.io.video import open_video
    from htd_refine.viz.render import RenderOptions, render_video
    from htd_refine.viz.scene import motion_from_sequence

    torch.set_num_threads(1)
    print(f"machine: {platform.machine()}, {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.1f} "
          f"(1 min), torch {torch.__version__}, python {platform.python_version()}")
    rows = []
    with tempfile.TemporaryDirectory(prefix="render-speed-") as tmp:
        for k in args.demos:
            demo = data_dir() / "hmr_outputs" / f"gvhmr_demo{k}"
            res, vid = demo / "hmr4d_results.pt", demo / "0_input_video.mp4"
            if not (res.is_file() and vid.is_file()):
                print(f"skip: {missing_message(f'GVHMR demo {k} (hmr4d_results.pt + 0_input_video.mp4)')}")
                continue
            refined = Path(tmp) / f"refined{k}.npz"
            assert cli(["refine", str(res), "-o", str(refined), "--iters", str(args.iters), "--quiet"]) == 0
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                motions = [motion_from_sequence(read_input(res), "init", label="GVHMR (init)")]
                motions += load_motions(refined, "refined", "HTD-Refine")
            video = open_video(vid)
            for preset in args.presets:
                for scale in args.scales:
                    out = Path(tmp) / f"r{k}_{preset}_{scale}.mp4"
                    st = render_video(
                        out, motions, video=video, options=RenderOptions(preset=preset, scale=scale, progress=False)
                    )
                    per = {n: 1e3 * v / st.frames for n, v in st.draw_s.items() if n != "setup"}
                    rows.append(
                        (
                            f"demo{k}",
                            st.frames,
                            f"{video.size[0]}x{video.size[1]}",
                            scale,
                            f"{st.size[0]}x{st.size[1]}",
                            preset,
                            st.frames_per_s,
                            1e3 * st.cpu_s / st.frames,
                            per,
                            1e3 * st.encode_s / st.frames,
                            out.stat().st_size / 1e6,
                        )
                    )
                    r = rows[-1]
                    print(
                        f"{r[0]} {r[1]} frames {r[2]} scale {r[3]:g} -> {r[4]} {r[5]}: {r[6]:.1f} frames/s wall, "
                        f"CPU {r[7]:.0f} ms/frame (all threads); drawing-thread CPU ms/frame "
                        + ", ".join(f"{n} {v:.1f}" for n, v in r[8].items())
                        + f"; encoder feed {r[9]:.1f}; {r[10]:.1f} MB",
                        flush=True,
                    )
    if not rows:
        return 0
    print("\n| clip | frames | input | scale | output | x264 preset | frames/s (wall) | CPU ms/frame, all threads | "
          "drawing-thread CPU ms/frame: overlay | world | strip | compose | encoder-feed thread CPU ms/frame |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        p = r[8]
        print(f"| {r[0]} | {r[1]} | {r[2]} | {r[3]:g} | {r[4]} | {r[5]} | {r[6]:.1f} | {r[7]:.0f} | {p['overlay']:.1f} "
              "| "
              f"{p['world']:.1f} | {p['trace']:.1f} | {p['compose']:.1f} | {r[9]:.1f} |")
    print(f"\nload average after: {os.getloadavg()[0]:.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
