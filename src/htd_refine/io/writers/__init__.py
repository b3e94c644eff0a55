"""Writers of refined motion in formats that HMR tooling and animation tools open.

======== ================================ ==================================================
format   function                         opens in
======== ================================ ==================================================
gvhmr    :func:`write_gvhmr`              GVHMR tooling (replaces ``hmr4d_results.pt``)
wham     :func:`write_wham`               WHAM tooling (``wham_output.pkl``-like)
amass    :func:`write_amass`              Blender SMPL-X add-on, aitviewer (z-up npz)
bvh      :func:`export_bvh`               Blender, Maya, Unity, MotionBuilder
glb      :func:`export_glb`               Blender, three.js, Unity, Godot, any glTF 2.0 tool
fbx      :func:`~.blender.export_fbx`     Blender, Unity, Unreal, Maya, Mixamo (needs bpy or Blender)
blend    :func:`~.blender.export_blend`   Blender: characters, animated camera, video background
npz      :func:`~htd_refine.io.npz.save_sequence_npz`  htd-refine itself
======== ================================ ==================================================

All writes are atomic (temporary file, then rename).
"""
from __future__ import annotations

from pathlib import Path

from .amass import write_amass
from .bvh_export import export_bvh, read_smpl_bvh
from .gltf import export_glb
from .gvhmr import write_gvhmr, write_wham

EXPORT_FORMATS = ("npz", "gvhmr", "wham", "amass", "bvh", "glb", "fbx", "blend")
#: Formats that hold every person of a several-person file in one file.
MULTI_PERSON_FORMATS = ("glb", "fbx", "blend")

__all__ = [
    "EXPORT_FORMATS",
    "MULTI_PERSON_FORMATS",
    "export_glb",
    "output_format",
    "write_output",
    "write_gvhmr",
    "write_wham",
    "write_amass",
    "export_bvh",
    "read_smpl_bvh",
]


def write_output(path, seq, to: str = "auto", *, template=None, body=None, units: str = "cm", **kw) -> Path:
    """Write ``seq`` as ``to`` (or from the suffix: .bvh, .pt → gvhmr, .pkl → wham, ``*amass*.npz`` → amass, .npz).

    template: the original GVHMR/WHAM file whose other keys are copied.
    units: BVH length unit, "cm" (default) or "m".
    """
    from ...core.errors import InputError
    from ..validate import check_finite_output, check_fps

    p = Path(path)
    check_fps(seq.fps, seq.meta.get("source", "input"), "fps")
    check_finite_output(
        p,
        "motion",
        global_orient=seq.global_orient,
        body_pose=seq.body_pose,
        transl=seq.transl,
        R_w2c=seq.R_w2c,
        t_w2c=seq.t_w2c,
        K=seq.K,
        betas=seq.betas,
    )
    to = output_format(p, to)
    if to == "gvhmr":
        return write_gvhmr(p, seq, template, body=body, **kw)
    if to == "wham":
        return write_wham(p, seq, template, body=body, **kw)
    if to == "amass":
        return write_amass(p, seq, body=body, **kw)
    if to == "bvh":
        return export_bvh(p, seq, body=body, units=units, **kw)
    if to in MULTI_PERSON_FORMATS:
        return write_scene(p, [seq], to, body=body, **kw)
    if to == "npz":
        from ..npz import save_sequence_npz

        return save_sequence_npz(p, seq)
    raise InputError(f"{p}: unknown output format {to!r}; expected one of {EXPORT_FORMATS}")


def output_format(path, to: str = "auto") -> str:
    """The export format: ``to``, or from the suffix of ``path`` when ``to`` is "auto"."""
    if to not in (None, "auto"):
        return to
    p = Path(path)
    suf = p.suffix.lower()
    to = {
        ".bvh": "bvh",
        ".pt": "gvhmr",
        ".pth": "gvhmr",
        ".pkl": "wham",
        ".glb": "glb",
        ".fbx": "fbx",
        ".blend": "blend",
    }.get(suf)
    return to or ("amass" if "amass" in p.name.lower() else "npz")


def write_scene(path, people, to: str, *, body=None, rig: str = "smpl", video=None, blender=None, **kw) -> Path:
    """Write every person of ``people`` into one GLB / FBX / .blend file (formats of :data:`MULTI_PERSON_FORMATS`)."""
    from ...body.mesh import has_mesh
    from ...core.errors import InputError
    from ..validate import check_finite_output, check_fps

    if body is not None and not has_mesh(body):
        raise InputError(
            f"{path}: {type(body).__name__} has no surface mesh; --to {to} needs the open body or an SMPL-family model"
        )
    for seq in people:
        check_fps(seq.fps, seq.meta.get("source", "input"), "fps")
        check_finite_output(
            Path(path),
            "motion",
            global_orient=seq.global_orient,
            body_pose=seq.body_pose,
            transl=seq.transl,
            R_w2c=seq.R_w2c,
            t_w2c=seq.t_w2c,
            K=seq.K,
            betas=seq.betas,
        )
    if to == "glb":
        return export_glb(path, people, body=body, rig=rig)
    from .blender import export_with_blender

    return export_with_blender(path, people, to, body=body, rig=rig, video=video, blender=blender)
