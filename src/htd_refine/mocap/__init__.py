"""Motion-capture loaders: BVH, CMU ASF/AMC, DeepMimic, ASE -> :class:`MocapClip`.

All clips are global joint positions (T, J, 3) in metres, world y-up, with
their fps.
"""

from .ase import ZUP_TO_YUP, load_ase
from .asf_amc import asf_unit_to_m, load_asf_amc, parse_amc, parse_asf
from .bvh import CMU_UNIT_TO_M, UNIT_SCALE, guess_unit_scale, load_bvh, parse_bvh, write_bvh
from .clip import SKELETON_TAGS, MocapClip
from .deepmimic import DEEPMIMIC_JOINTS, DEEPMIMIC_OFFSETS, DEEPMIMIC_PARENTS, load_deepmimic
from .discover import find_clips, load_clip, load_pool
from .glitch import GlitchReport, clean_glitches, find_glitches, joint_speeds
from .resample import resample_clip

__all__ = [
    "MocapClip", "SKELETON_TAGS",
    "load_bvh", "parse_bvh", "write_bvh", "guess_unit_scale", "UNIT_SCALE", "CMU_UNIT_TO_M",
    "load_asf_amc", "parse_asf", "parse_amc", "asf_unit_to_m",
    "load_deepmimic", "DEEPMIMIC_JOINTS", "DEEPMIMIC_PARENTS", "DEEPMIMIC_OFFSETS",
    "load_ase", "ZUP_TO_YUP",
    "resample_clip",
    "clean_glitches", "find_glitches", "joint_speeds", "GlitchReport",
    "find_clips", "load_clip", "load_pool",
]
