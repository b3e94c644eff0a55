"""Blender side of ``export --to fbx|blend``: a standalone script (no htd_refine import) run by the ``bpy``
module (``python blender_scene.py JOB.json``) or by a Blender executable
(``blender -b --factory-startup --python blender_scene.py -- JOB.json``); Blender 3.4 to 5.0.

It imports the GLB that :mod:`htd_refine.io.writers.gltf` wrote (skinned bodies, animation, video
camera) into an empty scene whose fps is the motion's, then either exports FBX with Blender's own
exporter (centimetres: 1 m = 100 FBX units, T-pose rest, no leaf bones, every frame baked) or
finishes the scene (exact intrinsics with principal point, the video as the camera's background and
as the compositor's backdrop, a sun, frame range) and saves a .blend.

The job JSON: ``glb``, ``out``, ``format`` ("fbx"|"blend"), ``fps``, ``frame_start``, ``frame_end``
(scene frames of the first and last key), ``K`` (T,3,3 or 3,3), ``image_size``, ``video`` (path or
null), ``video_start`` (scene frame of the video's frame 0).
"""
import json
import sys


def _args():
    argv = sys.argv
    return argv[argv.index("--") + 1:] if "--" in argv else argv[1:]


def _set_fps(scene, fps):
    scene.render.fps = max(1, int(round(fps)))
    scene.render.fps_base = scene.render.fps / float(fps)


def _camera_from_K(scene, cam, K, size):
    """Blender camera data that projects as the OpenCV K (fx = fy assumed; pixel aspect otherwise)."""
    w, h = size
    S = float(max(w, h))
    scene.render.resolution_x, scene.render.resolution_y = int(w), int(h)
    scene.render.resolution_percentage = 100
    fx, fy, cx, cy = K[0][0], K[1][1], K[0][2], K[1][2]
    scene.render.pixel_aspect_x, scene.render.pixel_aspect_y = 1.0, 1.0
    d = cam.data
    d.type = "PERSP"
    d.sensor_fit = "AUTO"
    d.sensor_width = 36.0
    d.lens_unit = "MILLIMETERS"
    f = fx if w >= h else fy
    d.lens = f * 36.0 / S
    d.shift_x = (w / 2.0 - cx) / S
    d.shift_y = (cy - h / 2.0) / S
    d.clip_start, d.clip_end = 0.01, 1000.0


def _key_intrinsics(scene, cam, Ks, size, start):
    """Keyframe lens and shift when K changes over time."""
    first = Ks[0]
    if all(k == first for k in Ks):
        _camera_from_K(scene, cam, first, size)
        return
    for i, K in enumerate(Ks):
        _camera_from_K(scene, cam, K, size)
        for prop in ("lens", "shift_x", "shift_y"):
            cam.data.keyframe_insert(prop, frame=start + i)


def _compositor_backdrop(bpy, scene, clip):
    """Render = bodies over the video (film transparent, alpha over the movie clip); Blender < 5 API."""
    scene.render.film_transparent = True
    if not hasattr(scene, "node_tree"):
        return False  # Blender 5 moved the compositor to node groups; the viewport background still shows the video
    scene.use_nodes = True
    tree = scene.node_tree
    for n in list(tree.nodes):
        tree.nodes.remove(n)
    rl = tree.nodes.new("CompositorNodeRLayers")
    mc = tree.nodes.new("CompositorNodeMovieClip")
    mc.clip = clip
    fit = tree.nodes.new("CompositorNodeScale")  # the clip at the render size, whatever resolution_percentage is
    fit.space = "RENDER_SIZE"
    fit.frame_method = "STRETCH"
    over = tree.nodes.new("CompositorNodeAlphaOver")
    comp = tree.nodes.new("CompositorNodeComposite")
    tree.links.new(mc.outputs["Image"], fit.inputs["Image"])
    tree.links.new(fit.outputs["Image"], over.inputs[1])
    tree.links.new(rl.outputs["Image"], over.inputs[2])
    tree.links.new(over.outputs["Image"], comp.inputs["Image"])
    return True


def main(job):
    import bpy
    import numpy

    if not hasattr(numpy, "bool"):  # Debian's Blender 3.4 glTF importer uses numpy.bool, gone in numpy >= 1.24
        numpy.bool = bool

    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    _set_fps(scene, job["fps"])
    bpy.ops.import_scene.gltf(filepath=job["glb"], bone_heuristic="TEMPERANCE")
    scene.frame_start, scene.frame_end = int(job["frame_start"]), int(job["frame_end"])
    if job["format"] == "fbx":
        bpy.ops.export_scene.fbx(
            filepath=job["out"], use_selection=False, object_types={"ARMATURE", "MESH", "CAMERA"},
            apply_unit_scale=True, apply_scale_options="FBX_SCALE_NONE", global_scale=1.0,
            axis_forward="-Z", axis_up="Y", add_leaf_bones=False, primary_bone_axis="Y", secondary_bone_axis="X",
            bake_anim=True, bake_anim_use_all_bones=True, bake_anim_use_nla_strips=False,
            bake_anim_use_all_actions=False, bake_anim_force_startend_keying=True, bake_anim_step=1.0,
            bake_anim_simplify_factor=0.0, path_mode="AUTO")
        return
    cam = next((o for o in scene.objects if o.type == "CAMERA"), None)
    if cam is not None:
        scene.camera = cam
        Ks = job["K"]
        Ks = [Ks] if not isinstance(Ks[0][0], list) else Ks
        _key_intrinsics(scene, cam, Ks, job["image_size"], int(job["frame_start"]))
        if job.get("video"):
            clip = bpy.data.movieclips.load(job["video"])
            clip.frame_start = int(job["video_start"])
            cam.data.show_background_images = True
            bg = cam.data.background_images.new()
            bg.source = "MOVIE_CLIP"
            bg.clip = clip
            bg.alpha = 1.0
            bg.frame_method = "FIT"
            _compositor_backdrop(bpy, scene, clip)
    sun = bpy.data.objects.new("sun", bpy.data.lights.new("sun", type="SUN"))
    sun.data.energy = 3.0
    sun.rotation_euler = (0.6, 0.2, 0.5)
    scene.collection.objects.link(sun)
    if scene.world is None:
        scene.world = bpy.data.worlds.new("World")
    scene.render.engine = "CYCLES"
    try:
        scene.cycles.samples = 32
        scene.cycles.device = "CPU"
        scene.cycles.use_denoising = False  # Debian's Blender is built without OpenImageDenoise
    except AttributeError:
        pass
    scene.frame_set(scene.frame_start)
    bpy.ops.wm.save_as_mainfile(filepath=job["out"], check_existing=False, relative_remap=False)


if __name__ == "__main__":
    with open(_args()[-1], encoding="utf-8") as f:
        main(json.load(f))
