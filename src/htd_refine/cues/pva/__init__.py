"""PVA-Net: temporal transformer predicting 2D keypoints, 3D camera-space joint
velocities (m/s) and accelerations (m/s^2) from monocular video (paper Sec. 3.2)."""

from .checkpoint import load_checkpoint, load_model, save_model
from .encoders import (
    KP_FEAT_DIM,
    NUM_JOINTS,
    VIT_CONFIGS,
    EncoderOutput,
    FrameEncoder,
    KeypointEncoder,
    ViTPoseEncoder,
    keypoints_to_pixels,
    make_keypoint_features,
)
from .heatmaps import argmax_decode, heatmap_to_norm, norm_to_heatmap, render_gaussian_heatmaps, soft_argmax_decode
from .losses import PVALossConfig, pva_losses
from .model import (
    DynamicsHead,
    HeatmapHead,
    KeypointRegressionHead,
    PVANet,
    PVANetConfig,
    PVAOutput,
    TargetStats,
    count_parameters,
)
from .optim_schedule import make_optimizer, step_lr_factor, train_step
from .rope import RotaryEmbedding
from .transformer import RoPESelfAttention, TemporalTransformer, TransformerBlock
from .vitpose_hf import VitPoseLoadError, VitPoseLoadReport, load_vitpose_hf, map_hf_key, read_state_dict

__all__ = [
    "load_checkpoint", "load_model", "save_model",
    "KP_FEAT_DIM", "NUM_JOINTS", "VIT_CONFIGS", "EncoderOutput", "FrameEncoder", "KeypointEncoder",
    "ViTPoseEncoder", "keypoints_to_pixels", "make_keypoint_features",
    "argmax_decode", "heatmap_to_norm", "norm_to_heatmap", "render_gaussian_heatmaps", "soft_argmax_decode",
    "PVALossConfig", "pva_losses",
    "DynamicsHead", "HeatmapHead", "KeypointRegressionHead", "PVANet", "PVANetConfig", "PVAOutput",
    "TargetStats", "count_parameters",
    "make_optimizer", "step_lr_factor", "train_step",
    "RotaryEmbedding", "RoPESelfAttention", "TemporalTransformer", "TransformerBlock",
    "VitPoseLoadError", "VitPoseLoadReport", "load_vitpose_hf", "map_hf_key", "read_state_dict",
]
