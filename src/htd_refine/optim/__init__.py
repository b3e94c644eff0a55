"""HTD-Refine optimizer: energy, scale calibration, Adam refinement, contact post-processing."""
from .config import CameraConfig, EnergyConfig, ScaleConfig, SolverConfig, StreamingConfig
from .energy import EnergyWeights, total_energy
from .postproc import PostprocConfig
from .refine import RefineConfig, RefineResult, refine
from .scale import ScaleResult, apply_scale, estimate_scale
from .solver_lm import LMSettings

__all__ = [
    "CameraConfig", "EnergyConfig", "EnergyWeights", "LMSettings", "ScaleConfig", "SolverConfig", "StreamingConfig",
    "PostprocConfig", "RefineConfig", "RefineResult", "ScaleResult", "apply_scale",
    "estimate_scale", "refine", "total_energy",
]
