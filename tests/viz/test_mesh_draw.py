"""render's skinned body: the NumPy z-buffer (viz/mesh_draw.rasterise) covers what it should, the nearest surface
wins whatever the order, a closed mesh has no cracks, and the world view draws the body as the painter path did."""
import numpy as np

from htd_refine.viz.mesh_draw import _front_faces, draw_meshes, mesh_prims, rasterise


def _inside(px, tri):
    """Pixel centres (N,2) inside (or on) triangle (3,2), by barycentric coordinates."""
    a, b, c = tri
    m = np.array([[b[0] - a[0], c[0] - a[0]], [b[1] - a[1], c[1] - a[1]]])
    uv = np.linalg.solve(m, (px - a).T).T
    return (uv >= -1e-9).all(1) & (uv.sum(1) <= 1 + 1e-9)


def test_coverage_and_depth_order():
    size = (40, 30)
    t_far = np.array([[2.0, 2.0], [35.0, 4.0], [10.0, 27.0]])
    t_near = np.array([[5.0, 5.0], [30.0, 10.0], [20.0, 25.0]])
    red, blue = np.array([200, 0, 0], np.uint8), np.array([0, 0, 200], np.uint8)
    ys, xs = np.mgrid[0:size[1], 0:size[0]]
    px = np.stack((xs.ravel(), ys.ravel()), 1).astype(float)
    for order in ((0, 1), (1, 0)):  # the nearest wins, whichever comes first
        tris = np.stack([(t_far, t_near)[i] for i in order])
        z = np.array([[5.0] * 3, [2.0] * 3])[list(order)]
        cols = np.stack([(red, blue)[i] for i in order])
        rgb, mask, (x0, y0) = rasterise(size, tris, z, cols)
        full = np.zeros((size[1], size[0]), bool)
        full[y0:y0 + mask.shape[0], x0:x0 + mask.shape[1]] = mask
        img = np.zeros((size[1], size[0], 3), np.uint8)
        img[y0:y0 + mask.shape[0], x0:x0 + mask.shape[1]] = rgb
        want = _inside(px, t_far) | _inside(px, t_near)
        assert np.array_equal(full.ravel(), want)
        near = _inside(px, t_near).reshape(full.shape)
        assert (img[near] == blue).all() and (img[full & ~near] == red).all()


def test_closed_surface_has_no_cracks():
    # a square split along its diagonal: every pixel centre inside the square is covered
    size = (32, 32)
    q = np.array([[3.3, 2.7], [28.6, 4.1], [27.2, 29.4], [2.1, 26.8]])
    tris = np.stack((q[[0, 1, 2]], q[[0, 2, 3]]))
    rgb, mask, (x0, y0) = rasterise(size, tris, np.full((2, 3), 3.0), np.full((2, 3), 100, np.uint8))
    ys, xs = np.mgrid[0:size[1], 0:size[0]]
    px = np.stack((xs.ravel(), ys.ravel()), 1).astype(float)
    want = (_inside(px, tris[0]) | _inside(px, tris[1])).reshape(size[1], size[0])
    full = np.zeros_like(want)
    full[y0:y0 + mask.shape[0], x0:x0 + mask.shape[1]] = mask
    assert np.array_equal(full, want) and want.sum() > 500


def test_body_matches_the_painter_path():
    """The open body in front of a pinhole camera: the z-buffer and Pillow's painter-sorted polygons (the previous
    drawing) colour the same pixels, up to the triangles' edges and the painter's own depth-order errors."""
    from PIL import Image, ImageDraw

    from htd_refine.body import SkeletonBody
    from htd_refine.body.mesh import skinned_mesh

    m = skinned_mesh(SkeletonBody())
    v = m.vertices.copy()
    v[:, 2] = 3.0 - v[:, 2]  # camera frame: the body 3 m ahead, facing the camera
    v[:, 1] = -(v[:, 1] - 0.9)
    f = 700.0

    def project(p):
        return np.concatenate((p[..., :1] / p[..., 2:3] * f + 240, p[..., 1:2] / p[..., 2:3] * f + 260), -1)

    colour = (40, 120, 220)
    a = Image.new("RGB", (480, 520))
    draw_meshes(a, [(v, m.faces, colour)], project)
    b = Image.new("RGB", (480, 520))
    d = ImageDraw.Draw(b)
    for _, _, xy, _, _, c in sorted(mesh_prims(v, m.faces, colour, project), key=lambda p: -p[0]):
        d.polygon(xy, fill=c)
    A, B = np.asarray(a).astype(int), np.asarray(b).astype(int)
    ca, cb = A.sum(-1) > 0, B.sum(-1) > 0
    assert ca.sum() > 10000  # the body is drawn
    assert (ca & cb).sum() / (ca | cb).sum() > 0.95  # same silhouette
    both = ca & cb
    assert np.mean(np.abs(A[both] - B[both]).sum(-1) == 0) > 0.9  # same flat shades
    tris, cols = _front_faces(v, m.faces, colour)
    assert len(tris) < len(m.faces) * 0.6  # back faces culled


def test_world_view_bodies_and_mixed_capsules():
    """The world view draws skinned bodies (z-buffer) and, where a motion has no parameters, capsules with the
    bodies' triangles in the capsules' painter order: both colours show in both cases."""
    import dataclasses

    from htd_refine.bench.retarget import synthetic_walk_params
    from htd_refine.sequence import MotionSequence
    from htd_refine.viz.render import _meshes
    from htd_refine.viz.scene import frame_lookup, ground_height, motion_from_sequence, timeline
    from htd_refine.viz.world import WorldPanel

    T = 4
    go, bp, tr = synthetic_walk_params(T, 30.0, np.random.default_rng(0))
    R = np.tile(np.diag([1.0, -1.0, -1.0]), (T, 1, 1))
    seq = MotionSequence(global_orient=go, body_pose=bp, transl=tr, R_w2c=R, t_w2c=np.tile([0.0, 1.0, 4.0], (T, 1)),
                         K=np.array([[500.0, 0, 320], [0, 500.0, 240], [0, 0, 1]]), fps=30.0, family="smpl",
                         image_size=(640, 480))
    other = seq.replace(transl=seq.transl + [0.8, 0.0, 0.0])
    a = motion_from_sequence(seq, "init", colour=(250, 120, 20))
    b = motion_from_sequence(other, "refined", colour=(20, 140, 250))

    def colours(ms):
        start, stop = timeline(ms)
        w = WorldPanel(
            ms, [frame_lookup(m, start, stop) for m in ms], (400, 400), ground_height(ms), meshes=_meshes(ms)
        )
        px = np.asarray(w.render(1)).reshape(-1, 3).astype(float)
        return [
            int((np.abs(px / np.maximum(px.sum(1, keepdims=True), 1) - np.array(c) / sum(c)).sum(1) < 0.05).sum())
            for c in (a.colour, b.colour)
        ]

    both = colours([a, b])
    assert min(both) > 1000, both  # two skinned bodies (the legend swatches alone: ~100-170 px)
    mixed = colours([dataclasses.replace(a, sequence=None), b])  # the first has no parameters: capsules
    assert min(mixed) > 1000, mixed


def test_batches_of_bounded_size_give_the_same_picture(monkeypatch):
    import htd_refine.viz.mesh_draw as md

    rng = np.random.default_rng(0)
    tris = rng.uniform(-20, 220, (60, 3, 2))
    z = rng.uniform(1, 5, (60, 3))
    cols = rng.integers(1, 255, (60, 3)).astype(np.uint8)
    ref = md.rasterise((200, 200), tris, z, cols)
    monkeypatch.setattr(md, "MAX_SAMPLES", 64)  # many small batches, and single big triangles over the limit
    out = md.rasterise((200, 200), tris, z, cols)
    assert out[2] == ref[2] and np.array_equal(out[0], ref[0]) and np.array_equal(out[1], ref[1])
    assert ref[1].sum() > 5000
