"""Per-frame encoders of PVA-Net behind one interface.

Batch convention (a ``Mapping[str, Tensor]``):

* ``"kp_feat"``  (B, L, 17, F) float: per-joint 2D keypoint features for
  :class:`KeypointEncoder`. The default F = 4 channels are, in order,
  ``[u_n, v_n, x_n, y_n]`` with ``(u_n, v_n)`` the box-normalized pixel
  coordinates (see :mod:`.heatmaps`) and ``x_n = (u - c_x)/f_x``,
  ``y_n = (v - c_y)/f_y`` the intrinsics-normalized coordinates. Build it with
  :func:`make_keypoint_features`.
* ``"kp_conf"``  (B, L, 17) float in [0, 1]: detector confidence.
* ``"init_feat"`` (B, L, 17, F2) float (only for a model with ``init_feat_dim = F2 > 0``):
  the HMR initialization's camera-space joints as features
  (:func:`htd_refine.cues.features.init_features`), a second input stream.
* ``"cam_feat"`` (B, L, F3) float (only for a model with ``cam_feat_dim = F3 > 0``): the
  camera's per-frame motion (:func:`htd_refine.cues.features.camera_features`).
* ``"images"``   (B, L, 3, H, W) float: ImageNet-normalized crops for
  :class:`ViTPoseEncoder`.
* ``"valid"``    (B, L) bool (optional): True for real frames, False for padding.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping

import torch
import torch.nn.functional as F
from torch import nn

NUM_JOINTS = 17
KP_FEAT_DIM = 4

# ViTPose backbone sizes (embed dim, depth, heads). mlp_ratio 4, patch 16, LN eps 1e-6.
VIT_CONFIGS: dict[str, dict[str, int]] = {
    "tiny": {"embed_dim": 64, "depth": 2, "n_heads": 2},
    "vit-s": {"embed_dim": 384, "depth": 12, "n_heads": 12},
    "vit-b": {"embed_dim": 768, "depth": 12, "n_heads": 12},
    "vit-l": {"embed_dim": 1024, "depth": 24, "n_heads": 16},
    "vit-h": {"embed_dim": 1280, "depth": 32, "n_heads": 16},
}


@dataclass
class EncoderOutput:
    """tokens: (B, L, C); feature_map: (B, L, C, h, w) or None (no spatial map)."""

    tokens: torch.Tensor
    feature_map: torch.Tensor | None = None


class FrameEncoder(nn.Module):
    """Base class: ``forward(batch) -> EncoderOutput``.

    Attributes:
        out_dim: channel count C of tokens / feature map.
        has_spatial: whether ``feature_map`` is produced.
    """

    out_dim: int
    has_spatial: bool = False

    def forward(self, batch: Mapping[str, torch.Tensor]) -> EncoderOutput:  # pragma: no cover
        raise NotImplementedError


def _intrinsics_fxfycxcy(K: torch.Tensor) -> torch.Tensor:
    """(..., 3, 3) matrices or (..., 4) [fx, fy, cx, cy] -> (..., 4)."""
    if K.shape[-2:] == (3, 3):
        return torch.stack((K[..., 0, 0], K[..., 1, 1], K[..., 0, 2], K[..., 1, 2]), dim=-1)
    if K.shape[-1] == 4:
        return K
    raise ValueError(f"intrinsics must be (...,3,3) or (...,4), got {tuple(K.shape)}")


def make_keypoint_features(
    kp_px: torch.Tensor,
    bbox_center: torch.Tensor,
    bbox_scale: torch.Tensor,
    K: torch.Tensor,
) -> torch.Tensor:
    """Build the default F = 4 keypoint features ``[u_n, v_n, x_n, y_n]``.

    Args:
        kp_px: (B, L, J, 2) keypoints in pixels.
        bbox_center: (B, L, 2) pixels.
        bbox_scale: (B, L) pixels (crop height, see :mod:`.heatmaps`).
        K: intrinsics, (3, 3), (4,), (B, L, 3, 3) or (B, L, 4) ([fx, fy, cx, cy]).

    Returns:
        (B, L, J, 4) features.
    """
    box = (kp_px - bbox_center[..., None, :]) / bbox_scale[..., None, None]
    k = _intrinsics_fxfycxcy(K.to(kp_px))
    if k.dim() > 1:  # per-frame (B, L, 4) -> broadcast over joints
        k = k.unsqueeze(-2)
    cam = (kp_px - k[..., 2:4]) / k[..., 0:2]
    return torch.cat((box, cam), dim=-1)


def keypoints_to_pixels(kp_norm: torch.Tensor, bbox_center: torch.Tensor, bbox_scale: torch.Tensor) -> torch.Tensor:
    """Inverse of the box normalization: (B, L, J, 2) normalized -> pixels."""
    return kp_norm * bbox_scale[..., None, None] + bbox_center[..., None, :]


class KeypointEncoder(FrameEncoder):
    """Embed one frame of 2D keypoints into a token (default, CPU-trainable).

    Joints whose confidence is below ``conf_threshold`` get their features
    replaced by a learned per-joint mask token, so the network sees "missing"
    rather than a wrong detection; the confidence itself is also an input.

    Args:
        dim: output token width C.
        num_joints: J.
        feat_dim: F, per-joint feature channels (default 4, see module doc).
        hidden: MLP hidden width.
        conf_threshold: joints with conf < threshold are masked.
    """

    def __init__(
        self,
        dim: int,
        num_joints: int = NUM_JOINTS,
        feat_dim: int = KP_FEAT_DIM,
        hidden: int = 256,
        conf_threshold: float = 0.1,
        dropout: float = 0.0,
        init_feat_dim: int = 0,
        cam_feat_dim: int = 0,
    ) -> None:
        super().__init__()
        self.init_feat_dim = int(init_feat_dim)
        self.cam_feat_dim = int(cam_feat_dim)
        self.out_dim = dim
        self.has_spatial = False
        self.num_joints = num_joints
        self.feat_dim = feat_dim
        self.conf_threshold = conf_threshold
        self.mask_token = nn.Parameter(torch.zeros(num_joints, feat_dim))
        self.mlp = nn.Sequential(
            nn.Linear(num_joints * (feat_dim + 1 + self.init_feat_dim), hidden),
            nn.GELU(),
            nn.Dropout(dropout),
            nn.Linear(hidden, dim),
            nn.LayerNorm(dim),
        )
        if self.cam_feat_dim:
            # The camera stream is added to the token through an MLP whose last layer starts at zero, so
            # a model fine-tuned from one without it starts from exactly that model's function.
            self.cam_mlp = nn.Sequential(nn.Linear(self.cam_feat_dim, hidden), nn.GELU(), nn.Linear(hidden, dim))
            nn.init.zeros_(self.cam_mlp[-1].weight)
            nn.init.zeros_(self.cam_mlp[-1].bias)

    def masked_features(self, feat: torch.Tensor, conf: torch.Tensor) -> torch.Tensor:
        """(B, L, J, F), (B, L, J) -> (B, L, J, F) with low-confidence joints replaced."""
        low = (conf < self.conf_threshold) | ~torch.isfinite(feat).all(dim=-1)
        feat = torch.nan_to_num(feat)
        return torch.where(low[..., None], self.mask_token.to(feat.dtype), feat)

    def forward(self, batch: Mapping[str, torch.Tensor]) -> EncoderOutput:
        feat, conf = batch["kp_feat"], batch["kp_conf"]
        B, L, J, Fd = feat.shape
        if J != self.num_joints or Fd != self.feat_dim:
            raise ValueError(f"kp_feat must be (B, L, {self.num_joints}, {self.feat_dim}), got {tuple(feat.shape)}")
        parts = [self.masked_features(feat, conf), conf[..., None].to(feat.dtype)]
        if self.init_feat_dim:
            if "init_feat" not in batch:
                raise ValueError("this PVA-Net takes the initialization's joints: batch needs 'init_feat' "
                                 f"(B, L, {self.num_joints}, {self.init_feat_dim})")
            init = batch["init_feat"].to(feat.dtype)
            if init.shape != (B, L, J, self.init_feat_dim):
                raise ValueError(f"init_feat must be {(B, L, J, self.init_feat_dim)}, got {tuple(init.shape)}")
            parts.append(torch.nan_to_num(init))
        x = torch.cat(parts, dim=-1)
        tokens = self.mlp(x.reshape(B, L, -1))
        if self.cam_feat_dim:
            if "cam_feat" not in batch:
                raise ValueError("this PVA-Net takes the camera's motion: batch needs 'cam_feat' "
                                 f"(B, L, {self.cam_feat_dim})")
            cam = batch["cam_feat"].to(tokens.dtype)
            if cam.shape != (B, L, self.cam_feat_dim):
                raise ValueError(f"cam_feat must be {(B, L, self.cam_feat_dim)}, got {tuple(cam.shape)}")
            tokens = tokens + self.cam_mlp(torch.nan_to_num(cam))
        return EncoderOutput(tokens=tokens)


# --------------------------------------------------------------------------------------
# ViTPose backbone. Module names mirror the Hugging Face ``VitPoseBackbone`` layout so
# that the checkpoint mapping in ``load_vitpose_hf`` is one-to-one (see its docstring).
# --------------------------------------------------------------------------------------


class _ViTAttention(nn.Module):
    def __init__(self, dim: int, n_heads: int) -> None:
        super().__init__()
        self.n_heads = n_heads
        self.query = nn.Linear(dim, dim)
        self.key = nn.Linear(dim, dim)
        self.value = nn.Linear(dim, dim)
        self.out = nn.Linear(dim, dim)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        B, N, C = x.shape
        hd = C // self.n_heads

        def split(t: torch.Tensor) -> torch.Tensor:
            return t.view(B, N, self.n_heads, hd).transpose(1, 2)

        y = F.scaled_dot_product_attention(split(self.query(x)), split(self.key(x)), split(self.value(x)))
        return self.out(y.transpose(1, 2).reshape(B, N, C))


class _ViTBlock(nn.Module):
    def __init__(self, dim: int, n_heads: int, mlp_ratio: float = 4.0, eps: float = 1e-6) -> None:
        super().__init__()
        self.layernorm_before = nn.LayerNorm(dim, eps=eps)
        self.attn = _ViTAttention(dim, n_heads)
        self.layernorm_after = nn.LayerNorm(dim, eps=eps)
        hidden = int(dim * mlp_ratio)
        self.fc1 = nn.Linear(dim, hidden)
        self.fc2 = nn.Linear(hidden, dim)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = x + self.attn(self.layernorm_before(x))
        return x + self.fc2(F.gelu(self.fc1(self.layernorm_after(x))))


class ViTPoseEncoder(FrameEncoder):
    """ViT backbone in the ViTPose layout (the paper's frame encoder).

    Patch embedding is a 16x16 stride-16 conv with padding 2 (as in ViTPose), so a
    256x192 crop yields a 16x12 grid. Position embeddings hold one extra (class)
    slot that is *added* to all patches, as in ViTPose.

    Args:
        size: key of :data:`VIT_CONFIGS` (``"tiny"`` for tests, ``"vit-l"`` for the paper).
        image_size: (H, W) of input crops; (256, 192) in the paper.
        frozen: freeze all weights and keep eval mode (paper: frozen backbone).
        chunk_frames: frames per backbone call, bounds memory on long clips.

    Output: feature map (B, L, C, H/16, W/16) after the final LayerNorm; tokens are
    its spatial average (B, L, C).
    """

    def __init__(
        self,
        size: str = "vit-l",
        image_size: tuple[int, int] = (256, 192),
        frozen: bool = True,
        chunk_frames: int = 64,
        patch_size: int = 16,
    ) -> None:
        super().__init__()
        if size not in VIT_CONFIGS:
            raise ValueError(f"unknown ViT size {size!r}; choose from {sorted(VIT_CONFIGS)}")
        cfg = VIT_CONFIGS[size]
        dim = cfg["embed_dim"]
        self.size = size
        self.out_dim = dim
        self.has_spatial = True
        self.image_size = (int(image_size[0]), int(image_size[1]))
        self.patch_size = patch_size
        self.chunk_frames = chunk_frames
        self.n_heads = cfg["n_heads"]
        self.patch_embed = nn.Conv2d(3, dim, kernel_size=patch_size, stride=patch_size, padding=2)
        self.grid = (self.image_size[0] // patch_size, self.image_size[1] // patch_size)
        self.pos_embed = nn.Parameter(torch.zeros(1, self.grid[0] * self.grid[1] + 1, dim))
        nn.init.trunc_normal_(self.pos_embed, std=0.02)
        self.blocks = nn.ModuleList(_ViTBlock(dim, cfg["n_heads"]) for _ in range(cfg["depth"]))
        self.norm = nn.LayerNorm(dim, eps=1e-6)
        self.frozen = frozen
        if frozen:
            self.freeze()

    def freeze(self) -> None:
        """requires_grad False on every weight and switch to eval mode."""
        self.frozen = True
        for p in self.parameters():
            p.requires_grad_(False)
        super().train(False)

    def train(self, mode: bool = True) -> "ViTPoseEncoder":
        # A frozen backbone must stay in eval mode even when the parent model trains.
        return super().train(mode and not self.frozen)

    def backbone(self, images: torch.Tensor) -> torch.Tensor:
        """images (N, 3, H, W) -> feature map (N, C, h, w)."""
        x = self.patch_embed(images)
        N, C, h, w = x.shape
        if (h, w) != self.grid:
            raise ValueError(f"image size {tuple(images.shape[-2:])} gives grid {(h, w)}, model expects {self.grid}")
        x = x.flatten(2).transpose(1, 2) + self.pos_embed[:, 1:] + self.pos_embed[:, :1]
        for blk in self.blocks:
            x = blk(x)
        x = self.norm(x)
        return x.transpose(1, 2).reshape(N, C, h, w)

    def forward(self, batch: Mapping[str, torch.Tensor]) -> EncoderOutput:
        images = batch["images"]
        B, L = images.shape[:2]
        flat = images.reshape(B * L, *images.shape[2:])
        with torch.set_grad_enabled(torch.is_grad_enabled() and not self.frozen):
            maps = torch.cat([self.backbone(c) for c in flat.split(self.chunk_frames)], dim=0)
        fmap = maps.view(B, L, *maps.shape[1:])
        return EncoderOutput(tokens=fmap.mean(dim=(-2, -1)), feature_map=fmap)
