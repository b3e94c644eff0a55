"""htd-refine view without a browser: the data block, frames and bad inputs."""
import json
import re

import numpy as np

from htd_refine.cli import main
from htd_refine.io.npz import save_sequence_npz
from htd_refine.viz.html import frustum_points, viewer_data
from htd_refine.viz.scene import motion_from_sequence
from tests.helpers.scenes import _seq


def _data(path):
    text = path.read_text(encoding="utf-8")
    block = re.search(r'<script type="application/json" id="htd-data">(.*?)</script>', text, re.S).group(1)
    return json.loads(block)


def test_data_block_has_every_motion(tmp_path):
    for name, dx in (("refined", 0.0), ("init", 0.4), ("gt", -0.4)):
        save_sequence_npz(tmp_path / f"{name}.npz", _seq(T=12, walk=1.0, dx=dx, kp=name == "refined"))
    out = tmp_path / "v.html"
    assert (
        main(
            [
                "view",
                str(tmp_path / "refined.npz"),
                "--init",
                str(tmp_path / "init.npz"),
                "--gt",
                str(tmp_path / "gt.npz"),
                "-o",
                str(out),
                "--joint",
                "right_wrist",
                "--title",
                "a </script> title",
            ]
        )
        == 0
    )
    d = _data(out)
    assert [m["kind"] for m in d["motions"]] == ["gt", "init", "refined"]
    assert d["numFrames"] == 12 and d["fps"] == 25.0 and d["jointNames"][d["defaultJoint"]] == "right_wrist"
    ref = motion_from_sequence(_seq(T=12, walk=1.0), "refined")
    assert np.allclose(np.reshape(d["motions"][2]["joints"], (12, 24, 3)), ref.joints, atol=1e-4)
    assert d["kp2d"] is not None and len(d["kp2d"]["points"]) == 12 * 34
    assert "a &lt;/script&gt; title" in out.read_text(encoding="utf-8")
    feet = d["motions"][2]["feet"]  # the strip's feet line (issue 21): against the GT shown
    assert feet.startswith("below ground ") and "skate" in feet and feet.endswith("/1000 vs gt")


def test_frustum_apex_is_camera_and_corners_project_to_image_corners():
    m = motion_from_sequence(_seq(T=4), "refined")
    P = frustum_points(m)
    assert np.allclose(P[:, 0], m.camera_centres())
    uv, z = m.project(P[:, 1:])
    w, h = m.image_size
    assert np.allclose(uv[0], [[0, 0], [w, 0], [w, h], [0, h]], atol=1e-6) and np.allclose(z, 0.4)


def test_viewer_data_is_finite_json():
    d = viewer_data([motion_from_sequence(_seq(T=5), "refined")])
    json.dumps(d, allow_nan=False)


def test_bad_inputs(tmp_path, capsys):
    save_sequence_npz(tmp_path / "refined.npz", _seq())
    (tmp_path / "bad.npz").write_bytes(b"junk")
    assert main(["view", str(tmp_path / "bad.npz"), "-o", str(tmp_path / "v.html")]) == 2
    assert "bad.npz" in capsys.readouterr().err
    (tmp_path / "afile").write_text("x")
    assert main(["view", str(tmp_path / "refined.npz"), "-o", str(tmp_path / "afile" / "v.html")]) == 2
    assert "afile" in capsys.readouterr().err
    assert main(["view", str(tmp_path / "refined.npz"), "-o", str(tmp_path / "refined.npz")]) == 2
    assert main(["view", str(tmp_path / "refined.npz"), "-o", str(tmp_path / "v.html"), "--joint", "elbow"]) == 2
    assert "elbow" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile", "bad.npz", "refined.npz"]


def test_long_motion_is_decimated_or_paged(tmp_path, capsys):
    """An hour cannot be one page of full-rate data: above ``--max-frames`` every k-th frame is kept
    (real time preserved: fps / k); ``--range A:B`` shows a section at the full rate."""
    save_sequence_npz(tmp_path / "refined.npz", _seq(T=100, walk=1.0, kp=True))
    out = tmp_path / "v.html"
    assert main(["view", str(tmp_path / "refined.npz"), "-o", str(out), "--max-frames", "30"]) == 0
    assert "1 frame in 4" in capsys.readouterr().out
    d = _data(out)
    full = motion_from_sequence(_seq(T=100, walk=1.0, kp=True), "refined")
    assert d["frameStride"] == 4 and d["numFrames"] == 25 and d["fps"] == 25.0 / 4 and d["startFrame"] == 0
    assert np.allclose(np.reshape(d["motions"][0]["joints"], (25, 24, 3)), full.joints[::4], atol=1e-4)
    assert len(d["kp2d"]["points"]) == 25 * 34
    assert main(["view", str(tmp_path / "refined.npz"), "-o", str(out), "--range", "40:60"]) == 0
    d = _data(out)
    assert d["frameStride"] == 1 and d["numFrames"] == 20 and d["startFrame"] == 40 and d["fps"] == 25.0
    assert np.allclose(np.reshape(d["motions"][0]["joints"], (20, 24, 3)), full.joints[40:60], atol=1e-4)
    assert main(["view", str(tmp_path / "refined.npz"), "-o", str(out), "--range", "200:"]) == 2
    assert main(["view", str(tmp_path / "refined.npz"), "-o", str(out), "--range", "x"]) == 2
    assert "--range" in capsys.readouterr().err
