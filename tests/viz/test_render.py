"""htd-refine render: the MP4 decodes, has T frames at the input's fps, the overlay is registered
to the image (drawn joints at their projected pixels, within 2 px), and bad inputs fail cleanly."""
import numpy as np
import pytest

pytest.importorskip("av")

from htd_refine.cli import main
from htd_refine.io.npz import save_sequence_npz
from htd_refine.io.video import VideoWriter, open_video
from htd_refine.viz.scene import COLOURS, motion_from_sequence
from tests.helpers.scenes import FPS, H, T, W, _seq


def _is(pixels, kind):
    """Pixels (N,3) whose colour is the motion's (H.264 keeps hue, not exact values, on thin lines)."""
    c = np.array(COLOURS[kind], float)
    p = pixels.astype(float)
    cos = (p @ c) / (np.linalg.norm(p, axis=1) * np.linalg.norm(c) + 1e-9)
    return (cos > 0.97) & (np.linalg.norm(p, axis=1) > 0.6 * np.linalg.norm(c))


def _video(path, n=T, size=(W, H), fps=FPS):
    with VideoWriter(path, fps=fps, size=size) as w:
        for i in range(n):
            w.write(np.full((size[1], size[0], 3), 30 + 10 * i, np.uint8))
    return path


def test_mp4_frames_fps_and_registration(tmp_path):
    seq = _seq()
    save_sequence_npz(tmp_path / "refined.npz", seq)
    out = tmp_path / "r.mp4"
    assert main(["render", str(tmp_path / "refined.npz"), "-o", str(out), "--no-trace", "--quiet"]) == 0
    v = open_video(out)
    assert v.num_frames == T and v.fps == pytest.approx(FPS)
    assert v.size[1] >= H and v.size[0] > W  # overlay + world view side by side
    frames = v.read_all()
    m = motion_from_sequence(seq, "refined")
    uv, z = m.project(m.joints)
    hits = misses = 0
    for f in (0, T - 1):
        img = frames[f].astype(float)
        for j in range(24):
            x, y = np.round(uv[f, j]).astype(int)
            assert 2 <= x < W - 2 and 2 <= y < H - 2
            win = img[y - 2:y + 3, x - 2:x + 3].reshape(-1, 3)  # within 2 px
            hits += _is(win, "refined").any()
        # away from the body (left of it, below the legend): background, not the motion's colour
        far = img[H - 20, 20]
        misses += _is(far[None], "refined").any()
    assert hits == 48 and misses == 0


def test_video_under_overlay_and_init_colour(tmp_path):
    save_sequence_npz(tmp_path / "refined.npz", _seq(kp=True))
    save_sequence_npz(tmp_path / "init.npz", _seq(dx=0.6))
    vid = _video(tmp_path / "in.mp4")
    out = tmp_path / "r.mp4"
    assert main(["render", str(tmp_path / "refined.npz"), "--init", str(tmp_path / "init.npz"), "--video", str(vid),
                 "-o", str(out), "--quiet", "--joint", "right_wrist"]) == 0
    frames = open_video(out).read_all()
    assert len(frames) == T
    m = motion_from_sequence(_seq(dx=0.6), "init")
    uv, _ = m.project(m.joints)
    x, y = np.round(uv[0, 0]).astype(int)  # init pelvis drawn in the init colour
    win = frames[0, y - 2:y + 3, x - 2:x + 3].reshape(-1, 3).astype(float)
    assert _is(win, "init").any() and not _is(win, "refined").any()
    # the video shows through: a corner pixel follows the input's grey level
    assert abs(int(frames[0, H - 5, 5, 1]) - 30) < 12 and abs(int(frames[5, H - 5, 5, 1]) - 80) < 12


def test_walking_world_view_changes(tmp_path):
    save_sequence_npz(tmp_path / "refined.npz", _seq(T=10, walk=1.2))
    out = tmp_path / "w.mp4"
    assert main(["render", str(tmp_path / "refined.npz"), "-o", str(out), "--quiet"]) == 0
    fr = open_video(out).read_all()
    world = fr[:, :H, W:]
    assert np.abs(world[0].astype(int) - world[-1].astype(int)).mean() > 0.5


@pytest.mark.parametrize("n,size,what", [(T + 3, (W, H), "frames"), (T, (W + 16, H), "px")])
def test_video_disagreeing_with_motion(tmp_path, capsys, n, size, what):
    save_sequence_npz(tmp_path / "refined.npz", _seq())
    vid = _video(tmp_path / "bad.mp4", n=n, size=size)
    out = tmp_path / "r.mp4"
    assert main(["render", str(tmp_path / "refined.npz"), "--video", str(vid), "-o", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "bad.mp4" in err and what in err and "Traceback" not in err
    assert not out.exists() and sorted(p.name for p in tmp_path.iterdir()) == ["bad.mp4", "refined.npz"]


def test_unreadable_video_and_unwritable_output(tmp_path, capsys):
    save_sequence_npz(tmp_path / "refined.npz", _seq())
    junk = tmp_path / "junk.mp4"
    junk.write_bytes(b"\x00" * 1000)
    assert (
        main(["render", str(tmp_path / "refined.npz"), "--video", str(junk), "-o", str(tmp_path / "r.mp4"), "--quiet"])
        == 2
    )
    assert "junk.mp4" in capsys.readouterr().err
    (tmp_path / "afile").write_text("x")
    bad_out = tmp_path / "afile" / "r.mp4"
    assert main(["render", str(tmp_path / "refined.npz"), "-o", str(bad_out), "--quiet"]) == 2
    assert "afile/r.mp4" in capsys.readouterr().err
    assert main(["render", str(tmp_path / "refined.npz"), "-o", str(tmp_path / "refined.npz"), "--quiet"]) == 2
    assert "is an input of this command" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile", "junk.mp4", "refined.npz"]


def test_bad_joint_name(tmp_path, capsys):
    save_sequence_npz(tmp_path / "refined.npz", _seq())
    assert (
        main(["render", str(tmp_path / "refined.npz"), "-o", str(tmp_path / "x.mp4"), "--joint", "elbow", "--quiet"])
        == 2
    )
    assert "elbow" in capsys.readouterr().err
    with pytest.raises(ValueError, match="unknown joint"):
        from htd_refine.viz.render import RenderOptions, render_video

        render_video(
            tmp_path / "x.mp4", [motion_from_sequence(_seq(), "refined")], options=RenderOptions(joint="elbow")
        )
    assert not (tmp_path / "x.mp4").exists()


def test_several_people_all_drawn(tmp_path):
    people = pytest.importorskip("htd_refine.io.people", reason="multi-person layout (htd_refine.io.people) not in "
                                                                "this tree")
    a, b = _seq(dx=-0.7), _seq(dx=0.7)
    path = tmp_path / "two.npz"
    people.save_people_npz(path, [a, b], np.arange(T), a.R_w2c, a.t_w2c, a.K)
    assert len(people.load_people(path)) == 2
    out = tmp_path / "r.mp4"
    assert main(["render", str(path), "-o", str(out), "--quiet", "--no-trace"]) == 0
    img = open_video(out).read_all()[0]
    for s in (a, b):
        m = motion_from_sequence(s, "refined")
        uv, _ = m.project(m.joints)
        x, y = np.round(uv[0, 0]).astype(int)
        assert _is(img[y - 2:y + 3, x - 2:x + 3].reshape(-1, 3), "refined").any()


def test_rotated_phone_video_is_upright_under_the_overlay(tmp_path):
    """A video stored sideways with a 90° display matrix: the motion's camera is for the upright frame."""
    import av

    save_sequence_npz(tmp_path / "refined.npz", _seq())
    path = tmp_path / "phone.mp4"
    c = av.open(str(path), "w")
    s = c.add_stream("libx264", rate=int(FPS))
    s.width, s.height, s.pix_fmt = H, W, "yuv420p"  # stored 240x320, shown 320x240
    s.set_display_rotation(90)
    for i in range(T):
        img = np.full((W, H, 3), 60, np.uint8)
        img[:, -40:] = (250, 40, 40)  # a red band on the stored right edge = the top once turned upright
        for p in s.encode(av.VideoFrame.from_ndarray(img, format="rgb24")):
            c.mux(p)
    for p in s.encode():
        c.mux(p)
    c.close()
    out = tmp_path / "r.mp4"
    assert (
        main(["render", str(tmp_path / "refined.npz"), "--video", str(path), "-o", str(out), "--quiet", "--no-trace"])
        == 0
    )
    fr = open_video(out).read_all()[0]
    assert fr[H - 10, W // 2, 0] < 120  # bottom of the camera view: grey
    assert fr[25, W // 2, 0] > 180 and fr[25, W // 2, 1] < 100  # top: the red band, upright


def test_track_starting_late_lands_on_its_video_frames(tmp_path):
    """A motion that carries video frame indices (a track from frame 3) may sit in a longer video."""
    pytest.importorskip("htd_refine.io.people")
    seq = _seq()
    from htd_refine.io.atomic import save_npz
    from htd_refine.io.npz import sequence_arrays

    save_npz(tmp_path / "late.npz", **sequence_arrays(seq), frames=np.arange(T) + 3)
    vid = _video(tmp_path / "long.mp4", n=T + 5)
    out = tmp_path / "r.mp4"
    assert (
        main(["render", str(tmp_path / "late.npz"), "--video", str(vid), "-o", str(out), "--quiet", "--no-trace"]) == 0
    )
    fr = open_video(out).read_all()
    assert len(fr) == T
    assert abs(int(fr[0, H - 5, 5, 1]) - (30 + 10 * 3)) < 12  # output frame 0 shows video frame 3
    # the same motion without frame indices must match the video's length
    save_sequence_npz(tmp_path / "plain.npz", seq)
    assert main(["render", str(tmp_path / "plain.npz"), "--video", str(vid), "-o", str(out), "--quiet"]) == 2
    assert (
        main(
            [
                "render",
                str(tmp_path / "plain.npz"),
                "--video",
                str(vid),
                "--video-start",
                "3",
                "-o",
                str(tmp_path / "s.mp4"),
                "--quiet",
                "--no-trace",
            ]
        )
        == 0
    )
    assert abs(int(open_video(tmp_path / "s.mp4").read_all()[0, H - 5, 5, 1]) - 60) < 12


def test_video_fps_differing_from_the_motion_is_noted(tmp_path, capsys):
    save_sequence_npz(tmp_path / "refined.npz", _seq())
    vid = _video(tmp_path / "v50.mp4", fps=50)
    out = tmp_path / "r.mp4"
    assert (
        main(["render", str(tmp_path / "refined.npz"), "--video", str(vid), "-o", str(out), "--quiet", "--no-trace"])
        == 0
    )
    assert "50 fps" in capsys.readouterr().err
    assert open_video(out).fps == pytest.approx(50)


def test_world_trails_are_bounded_in_time(monkeypatch):
    """Trajectories, camera path and footprints are drawn within ``TRAIL_S`` of the frame: a clip shorter
    than that renders exactly as with no bound, and a frame's cost does not grow with the motion's length."""
    from htd_refine.viz import world
    from htd_refine.viz.scene import frame_lookup, ground_height, motion_from_sequence

    m = motion_from_sequence(_seq(T=60, walk=1.0), "refined")
    lk = [frame_lookup(m, 0, 60)]

    def frame(f):
        return np.asarray(world.WorldPanel([m], lk, (160, 120), ground_height([m])).render(f))

    a = [frame(f) for f in (0, 30, 59)]
    monkeypatch.setattr(world, "TRAIL_S", 1e9)
    b = [frame(f) for f in (0, 30, 59)]
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    monkeypatch.setattr(world, "TRAIL_S", 0.4)  # 10 frames at 25 fps: the far trail disappears
    c = frame(59)
    assert not np.array_equal(c, a[2])


def test_long_motion_is_decimated_to_max_frames_in_real_time(tmp_path, capsys):
    """--max-frames: a timeline longer than N is drawn every k-th frame at fps/k (real time kept), with a note;
    0 draws every frame; a clip within the cap renders every frame as before."""
    from htd_refine.viz.render import render_stride

    assert render_stride(6, 0) == 1 and render_stride(6, 6) == 1 and render_stride(7, 6) == 2
    assert render_stride(108_000, 18_000) == 6 and render_stride(108_001, 18_000) == 7
    save_sequence_npz(tmp_path / "refined.npz", _seq())
    video = _video(tmp_path / "in.mp4")
    out = tmp_path / "r.mp4"
    args = ["render", str(tmp_path / "refined.npz"), "-o", str(out), "--no-trace", "--quiet", "--video", str(video)]
    assert main(args + ["--max-frames", "2"]) == 0  # T = 6 frames -> every 3rd: frames 0 and 3
    v = open_video(out)
    assert v.num_frames == 2 and v.fps == pytest.approx(FPS / 3)
    frames = v.read_all()
    bg = [int(frames[i][5, 5].mean()) for i in range(2)]  # the video's grey level: 30 + 10·(video frame)
    assert abs(bg[0] - 30) <= 3 and abs(bg[1] - 60) <= 3
    assert "drawing 1 frame in 3" in capsys.readouterr().err
    assert main(args + ["--max-frames", "0"]) == 0
    assert open_video(out).num_frames == T
    assert main(args) == 0  # the default cap (10 minutes at 30 fps) leaves a short clip whole
    assert open_video(out).num_frames == T and "frame" not in capsys.readouterr().err
    assert main(args + ["--max-frames", "-1"]) == 2


def test_world_ground_grid_draws_the_pixels_of_imagedraw_line(monkeypatch):
    """The grid's segments go to Pillow's draw_ink/draw_lines directly (speed): the same pixels as
    ``ImageDraw.line`` per segment, which an image with a palette still uses."""
    from PIL import ImageDraw

    from htd_refine.viz import world
    from htd_refine.viz.scene import frame_lookup, ground_height, motion_from_sequence

    m = motion_from_sequence(_seq(T=40, walk=1.0), "refined")
    panel = world.WorldPanel([m], [frame_lookup(m, 0, 40)], (200, 150), ground_height([m]))
    fast = [np.asarray(panel.render(f)) for f in (0, 20, 39)]

    class SamePalette:  # truthy, maps an RGB colour to itself: the old per-segment path, the same colours
        def getcolor(self, ink, image=None):
            return ink

    calls = []
    init, line = ImageDraw.ImageDraw.__init__, ImageDraw.ImageDraw.line

    def with_palette(self, *a, **k):
        init(self, *a, **k)
        self.palette = SamePalette()

    def counted(self, *a, **k):
        calls.append(1)
        return line(self, *a, **k)

    monkeypatch.setattr(ImageDraw.ImageDraw, "__init__", with_palette)
    monkeypatch.setattr(ImageDraw.ImageDraw, "line", counted)
    slow = [np.asarray(panel.render(f)) for f in (0, 20, 39)]
    assert len(calls) > 50  # the grid's segments took ImageDraw.line
    assert all(np.array_equal(a, b) for a, b in zip(fast, slow))
