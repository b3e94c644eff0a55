"""render and view end to end on the real GVHMR demo videos (skips without ../shared)."""
import pytest

pytest.importorskip("av")

from htd_refine.cli import main
from htd_refine.data import data_dir
from htd_refine.io.video import open_video
from tests.helpers.data_skips import needs

DEMOS = [data_dir() / "hmr_outputs" / f"gvhmr_demo{i}" for i in (1, 2)]


def test_render_and_view_real_gvhmr(tmp_path):
    """Both GVHMR demos (each one found): refine, render with the video, view."""
    demos = [d for d in DEMOS if (d / "hmr4d_results.pt").is_file() and (d / "0_input_video.mp4").is_file()]
    if not demos:
        files = [f"hmr_outputs/gvhmr_demo{i}/{f}" for i in (1, 2) for f in ("hmr4d_results.pt", "0_input_video.mp4")]
        pytest.skip(needs(*files, what="a real GVHMR output with its video (either demo)"))
    for demo in demos:
        _render_and_view(tmp_path / demo.name, demo)


def _render_and_view(tmp_path, demo):
    tmp_path.mkdir()
    res, vid = demo / "hmr4d_results.pt", demo / "0_input_video.mp4"
    refined = tmp_path / "refined.npz"
    assert (
        main(["refine", str(res), "-o", str(refined), "--iters", "10", "--cues", "none", "--no-postproc", "--quiet"])
        == 0
    )
    src = open_video(vid)
    out = tmp_path / "render.mp4"
    # a quarter of the 720x1280 resolution keeps the test fast; benchmarks/render_speed.py times full size
    assert (
        main(
            [
                "render",
                str(refined),
                "--input",
                str(res),
                "--video",
                str(vid),
                "-o",
                str(out),
                "--scale",
                "0.25",
                "--quiet",
            ]
        )
        == 0
    )
    v = open_video(out)
    assert v.num_frames == src.num_frames and v.fps == pytest.approx(src.fps)
    assert v.size[1] > src.size[1] * 0.25  # overlay + strip below
    html = tmp_path / "view.html"
    assert main(["view", str(refined), "--input", str(res), "-o", str(html)]) == 0
    assert html.stat().st_size > 500_000
