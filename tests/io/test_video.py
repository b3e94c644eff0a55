"""htd_refine.io.video: decoding (rotation metadata honoured), encoding (H.264, atomic), bad input."""
import os

import numpy as np
import pytest

av = pytest.importorskip("av")

from htd_refine.core.errors import InputError  # noqa: E402  (after the skip: PyAV is needed)
from htd_refine.io.video import VideoWriter, open_video, upright  # noqa: E402


def _pattern(i, w=48, h=32):
    """A frame with a bright marker block at the top-left and a frame-dependent grey level."""
    img = np.full((h, w, 3), (40 + 20 * i) % 220, np.uint8)
    img[:8, :12] = (250, 30, 30)
    return img


def _write_raw(path, n=6, w=48, h=32, rotation=None, rotate_tag=None, fps=30):
    """A test video written with PyAV directly (so the reader is not tested against itself)."""
    c = av.open(str(path), "w")
    s = c.add_stream("libx264", rate=fps)
    s.width, s.height, s.pix_fmt = w, h, "yuv420p"
    s.options = {"crf": "10"}
    if rotation is not None:
        s.set_display_rotation(rotation)
    if rotate_tag is not None:
        s.metadata["rotate"] = str(rotate_tag)
    for i in range(n):
        for p in s.encode(av.VideoFrame.from_ndarray(_pattern(i, w, h), format="rgb24")):
            c.mux(p)
    for p in s.encode():
        c.mux(p)
    c.close()
    return path


def test_reads_plain_video(tmp_path):
    v = open_video(_write_raw(tmp_path / "a.mp4", n=7))
    assert (v.num_frames, v.size, v.rotation) == (7, (48, 32), 0)
    assert v.fps == pytest.approx(30.0)
    frames = v.read_all()
    assert frames.shape == (7, 32, 48, 3) and frames.dtype == np.uint8
    # marker at the top-left, red
    assert frames[0, 2, 2, 0] > 200 and frames[0, 2, 2, 1] < 80
    # grey level follows the frame index: frames come in order
    assert np.all(np.diff(frames[:, 20, 30, 1].astype(int)) > 10)
    sub = list(v.frames(2, 4))
    assert len(sub) == 2 and np.abs(sub[0].astype(int) - frames[2]).max() == 0


@pytest.mark.parametrize("rot", [90, -90, 180])
def test_rotation_from_display_matrix(tmp_path, rot):
    v = open_video(_write_raw(tmp_path / "r.mp4", rotation=rot))
    assert v.rotation == rot % 360
    img = next(v.frames())
    expect = upright(_pattern(0), rot % 360)
    assert v.size == (expect.shape[1], expect.shape[0]) == (img.shape[1], img.shape[0])
    # the red marker lands where turning the source the same way puts it
    ys, xs = np.nonzero(expect[..., 0] > 200)
    yi, xi = np.nonzero((img[..., 0] > 200) & (img[..., 1] < 100))
    assert abs(ys.mean() - yi.mean()) < 1.5 and abs(xs.mean() - xi.mean()) < 1.5


def test_upright_turns_counter_clockwise():
    a = np.arange(6).reshape(2, 3)
    # a 90° counter-clockwise display rotation puts the top-right pixel at the top-left
    assert upright(a, 90)[0, 0] == a[0, -1]
    assert upright(a, 270)[0, 0] == a[-1, 0]
    assert upright(a, 0) is a


def test_writer_round_trip_and_fps(tmp_path):
    out = tmp_path / "sub" / "w.mp4"
    with VideoWriter(out, fps=25, size=(48, 32)) as w:
        for i in range(5):
            w.write(_pattern(i))
    v = open_video(out)
    assert (v.num_frames, v.size, v.codec) == (5, (48, 32), "h264")
    assert v.fps == pytest.approx(25.0)
    back = v.read_all()
    assert np.abs(back.astype(int) - np.stack([_pattern(i) for i in range(5)]).astype(int)).mean() < 6
    assert [p.name for p in out.parent.iterdir()] == ["w.mp4"]  # no temporary left


def test_writer_odd_size_pads_without_shifting(tmp_path):
    img = np.zeros((33, 47, 3), np.uint8)
    img[10:14, 20:24] = 255
    with VideoWriter(tmp_path / "o.mp4", fps=30, size=(47, 33)) as w:
        w.write(img)
        w.write(img)
    back = next(open_video(tmp_path / "o.mp4").frames())
    assert back.shape == (34, 48, 3)
    ys, xs = np.nonzero(back[..., 0] > 128)
    assert abs(ys.mean() - 11.5) < 0.6 and abs(xs.mean() - 21.5) < 0.6


def test_writer_failure_leaves_nothing(tmp_path):
    out = tmp_path / "x.mp4"
    out.write_bytes(b"old")
    with pytest.raises(RuntimeError):
        with VideoWriter(out, fps=30, size=(16, 16)) as w:
            w.write(np.zeros((16, 16, 3), np.uint8))
            raise RuntimeError("boom")
    assert out.read_bytes() == b"old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.mp4"]
    with pytest.raises(ValueError, match="shape"):
        with VideoWriter(tmp_path / "y.mp4", fps=30, size=(16, 16)) as w:
            w.write(np.zeros((8, 16, 3), np.uint8))
    assert not (tmp_path / "y.mp4").exists()


def test_writer_path_under_a_file(tmp_path):
    (tmp_path / "afile").write_text("x")
    with pytest.raises(InputError, match="afile/z.mp4: cannot (write|create)"):
        with VideoWriter(tmp_path / "afile" / "z.mp4", fps=30, size=(16, 16)) as w:
            w.write(np.zeros((16, 16, 3), np.uint8))
    with pytest.raises(InputError, match="output is a folder"):
        VideoWriter(tmp_path, fps=30, size=(16, 16)).__enter__()


@pytest.mark.skipif(os.geteuid() == 0, reason="root can write anywhere")
def test_writer_unwritable_path(tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        with pytest.raises(InputError, match="ro/z.mp4.*cannot write"):
            with VideoWriter(ro / "z.mp4", fps=30, size=(16, 16)) as w:
                w.write(np.zeros((16, 16, 3), np.uint8))
    finally:
        ro.chmod(0o700)


def test_unreadable_and_truncated(tmp_path):
    with pytest.raises(InputError, match="missing.mp4: no such file"):
        open_video(tmp_path / "missing.mp4")
    junk = tmp_path / "junk.mp4"
    junk.write_bytes(b"not a video at all" * 100)
    with pytest.raises(InputError, match="junk.mp4: not a readable video"):
        open_video(junk)
    good = _write_raw(tmp_path / "good.mp4", n=30, w=64, h=64)
    data = good.read_bytes()
    cut = tmp_path / "cut.mp4"
    cut.write_bytes(data[: len(data) // 2])  # moov atom at the end: the header is gone
    with pytest.raises(InputError, match="cut.mp4"):
        v = open_video(cut)
        list(v.frames())



def test_truncated_after_header(tmp_path):
    """moov atom first (faststart): the header promises more frames than the file holds."""
    path = tmp_path / "fs.mp4"
    c = av.open(str(path), "w", options={"movflags": "faststart"})
    s = c.add_stream("libx264", rate=30)
    s.width, s.height, s.pix_fmt = 64, 64, "yuv420p"
    rng = np.random.default_rng(0)
    for _ in range(40):
        for p in s.encode(
            av.VideoFrame.from_ndarray(rng.integers(0, 255, (64, 64, 3), dtype=np.uint8), format="rgb24")
        ):
            c.mux(p)
    for p in s.encode():
        c.mux(p)
    c.close()
    data = path.read_bytes()
    cut = tmp_path / "fscut.mp4"
    cut.write_bytes(data[: len(data) // 2])
    v = open_video(cut)
    assert v.num_frames == 40
    with pytest.raises(InputError, match="fscut.mp4: video is truncated"):
        list(v.frames())


def test_old_rotate_tag():
    """Old files carry a clockwise 'rotate' tag instead of a display matrix."""
    from htd_refine.io.video import _rotation_of

    class S:
        metadata = {"rotate": "90"}

    class F:
        rotation = 0

    assert _rotation_of(S, F) == 270  # 90° clockwise = 270° counter-clockwise
    F.rotation = 90
    assert _rotation_of(S, F) == 90  # the display matrix wins


def test_writer_accepts_pil_images(tmp_path):
    from PIL import Image

    with VideoWriter(tmp_path / "p.mp4", fps=30, size=(48, 32)) as w:
        for i in range(3):
            w.write(Image.fromarray(_pattern(i)))
        w.write(_pattern(3))  # arrays and images mix
    back = open_video(tmp_path / "p.mp4").read_all()
    assert back.shape == (4, 32, 48, 3)
    assert np.abs(back.astype(int) - np.stack([_pattern(i) for i in range(4)]).astype(int)).mean() < 6
