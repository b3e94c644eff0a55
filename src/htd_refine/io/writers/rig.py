"""Bone names of the exported rigs (GLB, FBX, .blend): SMPL's own, or Mixamo's.

``smpl``: SMPL's joint names (``pelvis``, ``left_hip``, ...). ``mixamo``: the names Mixamo gives
its characters (``mixamorig:Hips``, ...), which Unity's humanoid auto-mapping, Unreal's IK
retargeter presets and Blender's retargeting add-ons recognise. SMPL's ``left_hand``/``right_hand``
(the knuckles) become the middle finger's first bone; ``left_foot`` (the ball) ``LeftToeBase``.
"""
from __future__ import annotations

from ...conventions import SMPL_JOINT_NAMES

RIGS = ("smpl", "mixamo")

_MIXAMO = {
    "pelvis": "Hips", "spine1": "Spine", "spine2": "Spine1", "spine3": "Spine2", "neck": "Neck", "head": "Head",
}
for _s, _S in (("left", "Left"), ("right", "Right")):
    _MIXAMO.update({
        f"{_s}_hip": f"{_S}UpLeg", f"{_s}_knee": f"{_S}Leg", f"{_s}_ankle": f"{_S}Foot", f"{_s}_foot": f"{_S}ToeBase",
        f"{_s}_collar": f"{_S}Shoulder", f"{_s}_shoulder": f"{_S}Arm", f"{_s}_elbow": f"{_S}ForeArm",
        f"{_s}_wrist": f"{_S}Hand", f"{_s}_hand": f"{_S}HandMiddle1",
    })


def bone_names(rig: str = "smpl", num_joints: int = 24) -> list[str]:
    """Names of the first ``num_joints`` SMPL joints in rig ``rig``."""
    if rig not in RIGS:
        raise ValueError(f"unknown rig {rig!r}; expected one of {', '.join(RIGS)}")
    names = list(SMPL_JOINT_NAMES[:num_joints])
    return names if rig == "smpl" else [f"mixamorig:{_MIXAMO[n]}" for n in names]
