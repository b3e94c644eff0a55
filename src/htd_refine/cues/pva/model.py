"""PVA-Net: frame encoder -> 8-block RoPE temporal transformer -> keypoint / velocity /
acceleration heads (paper Sec. 3.2, supp. B).

Two variants share the temporal core and the dynamics heads:

* ``encoder="keypoint"`` (default, CPU-trainable): input = 2D detections
  (``kp_feat``, ``kp_conf``, see :mod:`.encoders`); one token per frame; the
  keypoint head is an MLP regressing refined normalized keypoints.
* ``encoder="vitpose"`` (the paper's): frozen ViTPose backbone on image crops;
  the temporal transformer runs either per spatial location
  (``temporal_mode="spatial"``, default: tokens (B, L, C, h, w) are reshaped to
  (B*h*w, L, C), our reading of "features ... reshaped and processed by a temporal
  transformer" and the only reading under which the velocity decoder's
  "conv + spatial average pooling" after the transformer is meaningful) or on the
  spatially averaged frame tokens (``"token"``, cheaper; the temporal context is
  broadcast-added to the spatial map). The keypoint head is ViTPose's classic
  decoder (2 deconvs + 1x1 conv) producing 17 heatmaps, decoded by argmax.

Velocity / acceleration heads: ``conv -> spatial average pool -> 2-block RoPE
transformer -> MLP -> 17x3``. Without a spatial map (keypoint encoder) the conv
is a temporal Conv1d (kernel 3) over the per-frame tokens, which gives the head a
local finite-difference-like receptive field; the rest is identical.

Units: ``vel`` and ``acc`` are predicted in *normalized* units
``(x - mean) / std`` using :class:`TargetStats` stored as buffers in the model
(so checkpoints carry them); :meth:`PVANet.denormalize` returns m/s and m/s^2 in
the OpenCV camera frame. ``kp2d`` is in the box-normalized coordinates of
:mod:`.heatmaps` (map back with :func:`.encoders.keypoints_to_pixels`).
Frame-index conventions follow the paper: ``vel[:, t]`` is defined for t >= 1
(frame t minus frame t-1), ``acc[:, t]`` for 1 <= t <= L-2; values at other
indices are produced but carry no meaning.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, Mapping

import torch
from torch import nn

from .encoders import KP_FEAT_DIM, NUM_JOINTS, FrameEncoder, KeypointEncoder, ViTPoseEncoder
from .heatmaps import argmax_decode, soft_argmax_decode
from .transformer import TemporalTransformer


@dataclass
class PVANetConfig:
    """Hyper-parameters of :class:`PVANet` (plain types only: stored in checkpoints).

    ``d_model=None`` means "use the encoder width" (1024 for ViT-L), which lets the
    ViTPose classic head weights load into the keypoint head.
    """

    encoder: str = "keypoint"  # "keypoint" | "vitpose"
    num_joints: int = NUM_JOINTS
    # Keep d_model / n_heads a multiple of 16 (32 here): on CPU, SDPA with e.g. head
    # size 40 falls off the fast kernel path and runs ~20x slower (measured).
    d_model: int | None = 128
    n_blocks: int = 8
    n_heads: int = 4
    mlp_ratio: float = 4.0
    dropout: float = 0.1  # residual / MLP / embedding dropout
    attn_dropout: float = 0.0
    rope_base: float = 10000.0
    # keypoint encoder / regression head
    kp_feat_dim: int = KP_FEAT_DIM
    kp_hidden: int = 256
    kp_conf_threshold: float = 0.1
    # second input stream: the HMR initialization's camera-space joints (0 = keypoints only)
    init_feat_dim: int = 0
    # "init": the vel / acc heads predict a correction added to the init's smoothed dynamics
    # (htd_refine.cues.features VEL_BASE / ACC_BASE); "none": they predict the dynamics alone
    dyn_base: str = "none"
    # camera stream (issue 27): per-frame camera-motion features (htd_refine.cues.features.camera_features,
    # 0 = none) added to the frame tokens through a zero-initialised MLP (a fine-tune starts as its parent)
    cam_feat_dim: int = 0
    # "camera": vel / acc in each frame's camera frame (the paper's); "stabilised": the world motion in the
    # camera's orientation, camera motion removed (inference adds the camera's share back; cues.features)
    dyn_frame: str = "camera"
    # per joint-frame uncertainty heads (log std of vel / acc, normalized units), trained by a Gaussian NLL
    # on the detached mean: the mean's function is untouched by them
    uncertainty: bool = False
    # ViTPose encoder / heatmap head
    vit_size: str = "vit-l"
    image_size: tuple[int, int] = (256, 192)
    freeze_backbone: bool = True
    chunk_frames: int = 64
    temporal_mode: str = "spatial"  # "spatial" | "token"
    deconv_channels: int = 256
    head_mlp_layers: int = 0  # extra 1x1 conv+ReLU layers before the final 1x1 conv
    soft_argmax: bool = False
    soft_argmax_beta: float = 100.0
    # velocity / acceleration heads
    dyn_dim: int = 128
    dyn_blocks: int = 2
    dyn_heads: int = 4
    dyn_kernel: int = 3

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["image_size"] = list(self.image_size)
        return d

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> "PVANetConfig":
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = set(d) - names
        if unknown:
            raise ValueError(f"unknown PVANetConfig keys: {sorted(unknown)}")
        kw = dict(d)
        if "image_size" in kw:
            kw["image_size"] = tuple(int(v) for v in kw["image_size"])
        return cls(**kw)

    @classmethod
    def vitpose(cls, size: str = "vit-l", **kw: Any) -> "PVANetConfig":
        """Image-encoder config; ``d_model`` defaults to the backbone width."""
        kw.setdefault("d_model", None)
        kw.setdefault("n_heads", 16 if size in ("vit-l", "vit-h") else 4)
        return cls(encoder="vitpose", vit_size=size, **kw)


@dataclass
class PVAOutput:
    """PVA-Net outputs. Shapes: B batch, L frames, J joints.

    kp2d: (B, L, J, 2) box-normalized keypoints.
    kp_score: (B, L, J) heatmap maxima (image model) or None (keypoint model).
    heatmaps: (B, L, J, h', w') (image model) or None.
    vel: (B, L, J, 3) velocity, normalized units unless ``normalized`` is False (m/s).
    acc: (B, L, J, 3) acceleration, normalized units unless ``normalized`` is False (m/s^2).
    """

    kp2d: torch.Tensor
    vel: torch.Tensor
    acc: torch.Tensor
    heatmaps: torch.Tensor | None = None
    kp_score: torch.Tensor | None = None
    normalized: bool = True
    #: (B, L, J) log std of the velocity / acceleration error per joint (same for the 3 axes), normalized
    #: units; None without uncertainty heads. :meth:`PVANet.denormalize` leaves them normalized.
    vel_logstd: torch.Tensor | None = None
    acc_logstd: torch.Tensor | None = None


class TargetStats(nn.Module):
    """Mean / std of velocity and acceleration targets, stored as buffers.

    Always stored per joint and axis, shape (J, 3); :meth:`fit` supports
    ``mode="per_joint_axis"`` (default), ``"per_axis"`` (shared over joints) or
    ``"global"`` (one scalar each), replicated to (J, 3). Units: m/s and m/s^2.
    """

    vel_mean: torch.Tensor
    vel_std: torch.Tensor
    acc_mean: torch.Tensor
    acc_std: torch.Tensor

    def __init__(self, num_joints: int = NUM_JOINTS) -> None:
        super().__init__()
        self.register_buffer("vel_mean", torch.zeros(num_joints, 3))
        self.register_buffer("vel_std", torch.ones(num_joints, 3))
        self.register_buffer("acc_mean", torch.zeros(num_joints, 3))
        self.register_buffer("acc_std", torch.ones(num_joints, 3))

    @staticmethod
    def _moments(x: torch.Tensor, mode: str, eps: float) -> tuple[torch.Tensor, torch.Tensor]:
        x = x.reshape(-1, *x.shape[-2:]).double()  # (N, J, 3)
        ok = torch.isfinite(x)
        dims = {"per_joint_axis": (0,), "per_axis": (0, 1), "global": (0, 1, 2)}[mode]
        n = ok.sum(dim=dims, keepdim=True).clamp_min(1)
        x0 = torch.where(ok, x, torch.zeros_like(x))
        mean = x0.sum(dim=dims, keepdim=True) / n
        var = (torch.where(ok, x - mean, torch.zeros_like(x)) ** 2).sum(dim=dims, keepdim=True) / n
        shape = x.shape[1:]
        return mean.expand(1, *shape)[0].float(), var.sqrt().clamp_min(eps).expand(1, *shape)[0].float()

    @torch.no_grad()
    def fit(self, vel: torch.Tensor, acc: torch.Tensor, mode: str = "per_joint_axis",
            eps: float = 1e-3) -> "TargetStats":
        """Fit from samples (..., J, 3); non-finite entries (undefined frames) are ignored."""
        vm, vs = self._moments(vel, mode, eps)
        am, as_ = self._moments(acc, mode, eps)
        self.set(vm, vs, am, as_)
        return self

    @torch.no_grad()
    def set(self, vel_mean: torch.Tensor, vel_std: torch.Tensor, acc_mean: torch.Tensor, acc_std: torch.Tensor) -> None:
        """Set statistics; each argument broadcastable to (J, 3)."""
        for name, v in (("vel_mean", vel_mean), ("vel_std", vel_std), ("acc_mean", acc_mean), ("acc_std", acc_std)):
            buf = getattr(self, name)
            buf.copy_(torch.as_tensor(v, dtype=buf.dtype).expand_as(buf))

    def normalize(
        self, vel: torch.Tensor | None, acc: torch.Tensor | None
    ) -> tuple[torch.Tensor | None, torch.Tensor | None]:
        """Physical (..., J, 3) -> normalized."""
        nv = None if vel is None else (vel - self.vel_mean.to(vel)) / self.vel_std.to(vel)
        na = None if acc is None else (acc - self.acc_mean.to(acc)) / self.acc_std.to(acc)
        return nv, na

    def denormalize(self, vel: torch.Tensor, acc: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Normalized (..., J, 3) -> m/s, m/s^2."""
        return vel * self.vel_std.to(vel) + self.vel_mean.to(vel), acc * self.acc_std.to(acc) + self.acc_mean.to(acc)


class HeatmapHead(nn.Module):
    """ViTPose classic decoder: 2 x (deconv 4x4 s2, BN, ReLU), [1x1 conv+ReLU]*k, 1x1 conv.

    Module names equal Hugging Face's ``VitPoseClassicDecoder`` (``deconv1``,
    ``batchnorm1``, ``deconv2``, ``batchnorm2``, ``conv``) so that ``head.*`` keys load
    directly when ``in_dim`` equals the checkpoint width. (N, C, h, w) -> (N, J, 4h, 4w).
    """

    def __init__(self, in_dim: int, num_joints: int = NUM_JOINTS, channels: int = 256, mlp_layers: int = 0) -> None:
        super().__init__()
        self.deconv1 = nn.ConvTranspose2d(in_dim, channels, 4, stride=2, padding=1, bias=False)
        self.batchnorm1 = nn.BatchNorm2d(channels)
        self.deconv2 = nn.ConvTranspose2d(channels, channels, 4, stride=2, padding=1, bias=False)
        self.batchnorm2 = nn.BatchNorm2d(channels)
        mlp: list[nn.Module] = []
        for _ in range(mlp_layers):
            mlp += [nn.Conv2d(channels, channels, 1), nn.ReLU()]
        self.mlp = nn.Sequential(*mlp)
        self.conv = nn.Conv2d(channels, num_joints, 1)
        self.act = nn.ReLU()

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = self.act(self.batchnorm1(self.deconv1(x)))
        x = self.act(self.batchnorm2(self.deconv2(x)))
        return self.conv(self.mlp(x))


class KeypointRegressionHead(nn.Module):
    """MLP on temporal tokens -> refined normalized keypoints (keypoint encoder).

    Predicts a residual over the confident input keypoints; joints below the
    confidence threshold get a zero base, i.e. are regressed from temporal context
    (occlusion filling). (B, L, C), base (B, L, J, 2) -> (B, L, J, 2).
    """

    def __init__(self, dim: int, num_joints: int = NUM_JOINTS, hidden: int = 256) -> None:
        super().__init__()
        self.num_joints = num_joints
        self.mlp = nn.Sequential(nn.Linear(dim, hidden), nn.GELU(), nn.Linear(hidden, num_joints * 2))

    def forward(self, z: torch.Tensor, base: torch.Tensor) -> torch.Tensor:
        B, L, _ = z.shape
        return base + self.mlp(z).view(B, L, self.num_joints, 2)


class DynamicsHead(nn.Module):
    """Velocity or acceleration decoder: conv -> spatial avg pool -> RoPE transformer -> MLP.

    Args:
        in_dim: input channels.
        spatial: input is a map (B, L, C, h, w) (Conv2d 3x3) or tokens (B, L, C)
            (temporal Conv1d with ``kernel`` taps).
    Output: (B, L, J, 3).
    """

    def __init__(
        self,
        in_dim: int,
        dim: int = 128,
        num_joints: int = NUM_JOINTS,
        spatial: bool = False,
        n_blocks: int = 2,
        n_heads: int = 4,
        mlp_ratio: float = 4.0,
        dropout: float = 0.0,
        kernel: int = 3,
        rope_base: float = 10000.0,
        attn_dropout: float = 0.0,
        uncertainty: bool = False,
        logstd_init: float = 0.0,
    ) -> None:
        super().__init__()
        self.spatial = spatial
        self.num_joints = num_joints
        if spatial:
            self.conv: nn.Module = nn.Conv2d(in_dim, dim, 3, padding=1)
        else:
            self.conv = nn.Conv1d(in_dim, dim, kernel, padding=kernel // 2)
        self.act = nn.GELU()
        self.temporal = TemporalTransformer(dim, n_blocks, n_heads, mlp_ratio, dropout, rope_base, attn_dropout)
        self.mlp = nn.Sequential(nn.Linear(dim, dim), nn.GELU(), nn.Linear(dim, num_joints * 3))
        # Start at the target mean (0 in normalized units): stable first steps.
        nn.init.zeros_(self.mlp[-1].weight)
        nn.init.zeros_(self.mlp[-1].bias)
        self.unc: nn.Module | None = None
        if uncertainty:
            # On the *detached* head features: the uncertainty never changes the mean's function.
            self.unc = nn.Sequential(nn.Linear(dim, dim), nn.GELU(), nn.Linear(dim, num_joints))
            nn.init.zeros_(self.unc[-1].weight)
            nn.init.constant_(self.unc[-1].bias, logstd_init)
        self.last_logstd: torch.Tensor | None = None

    def forward(self, x: torch.Tensor, valid: torch.Tensor | None, positions: torch.Tensor | None) -> torch.Tensor:
        B, L = x.shape[:2]
        if self.spatial:
            y = self.act(self.conv(x.flatten(0, 1))).mean(dim=(-2, -1)).view(B, L, -1)
        else:
            if valid is not None:  # padded frames must not leak into neighbours through the conv
                x = x * valid[..., None].to(x.dtype)
            y = self.act(self.conv(x.transpose(1, 2))).transpose(1, 2)
        y = self.temporal(y, valid, positions)
        self.last_logstd = None if self.unc is None else self.unc(y.detach()).view(B, L, self.num_joints)
        return self.mlp(y).view(B, L, self.num_joints, 3)


class PVANet(nn.Module):
    """PVA-Net. ``forward(batch) -> PVAOutput`` (batch keys in :mod:`.encoders`).

    Optional ``batch["positions"]``: (L,) or (B, L) frame indices for RoPE
    (default 0..L-1).
    """

    def __init__(self, config: PVANetConfig | None = None) -> None:
        super().__init__()
        cfg = config or PVANetConfig()
        self.config = cfg
        J = cfg.num_joints
        if cfg.encoder == "keypoint":
            d = cfg.d_model or 128
            self.encoder: FrameEncoder = KeypointEncoder(
                d,
                J,
                cfg.kp_feat_dim,
                cfg.kp_hidden,
                cfg.kp_conf_threshold,
                cfg.dropout,
                cfg.init_feat_dim,
                cfg.cam_feat_dim,
            )
            self.in_proj: nn.Module = nn.Identity()
            spatial = False
        elif cfg.encoder == "vitpose":
            self.encoder = ViTPoseEncoder(cfg.vit_size, cfg.image_size, cfg.freeze_backbone, cfg.chunk_frames)
            d = cfg.d_model or self.encoder.out_dim
            self.in_proj = nn.Identity() if d == self.encoder.out_dim else nn.Conv2d(self.encoder.out_dim, d, 1)
            if cfg.temporal_mode not in ("spatial", "token"):
                raise ValueError(f"temporal_mode must be 'spatial' or 'token', got {cfg.temporal_mode!r}")
            spatial = True
        else:
            raise ValueError(f"unknown encoder {cfg.encoder!r} (use 'keypoint' or 'vitpose')")
        self.d_model = d
        self.temporal = TemporalTransformer(
            d, cfg.n_blocks, cfg.n_heads, cfg.mlp_ratio, cfg.dropout, cfg.rope_base, cfg.attn_dropout
        )
        if spatial:
            self.kp_head: nn.Module = HeatmapHead(d, J, cfg.deconv_channels, cfg.head_mlp_layers)
        else:
            self.kp_head = KeypointRegressionHead(d, J, cfg.kp_hidden)
        dyn = dict(
            dim=cfg.dyn_dim,
            num_joints=J,
            spatial=spatial,
            n_blocks=cfg.dyn_blocks,
            n_heads=cfg.dyn_heads,
            mlp_ratio=cfg.mlp_ratio,
            dropout=cfg.dropout,
            kernel=cfg.dyn_kernel,
            rope_base=cfg.rope_base,
            attn_dropout=cfg.attn_dropout,
        )
        # log std init ≈ the shipped model's validation RMSE in normalized units (L_V 0.077, L_A 0.21)
        self.vel_head = DynamicsHead(d, **dyn, uncertainty=cfg.uncertainty, logstd_init=-1.3)  # type: ignore[arg-type]
        self.acc_head = DynamicsHead(d, **dyn, uncertainty=cfg.uncertainty, logstd_init=-0.8)  # type: ignore[arg-type]
        if cfg.dyn_frame not in ("camera", "stabilised"):
            raise ValueError(f"dyn_frame must be 'camera' or 'stabilised', got {cfg.dyn_frame!r}")
        if cfg.dyn_frame == "stabilised" and cfg.cam_feat_dim <= 0:
            raise ValueError("dyn_frame='stabilised' needs the camera stream (cam_feat_dim > 0)")
        self.stats = TargetStats(J)
        if cfg.dyn_base not in ("none", "init"):
            raise ValueError(f"dyn_base must be 'none' or 'init', got {cfg.dyn_base!r}")
        if cfg.dyn_base == "init" and (cfg.encoder != "keypoint" or cfg.init_feat_dim < 13):
            raise ValueError("dyn_base='init' needs the keypoint encoder with the init stream (init_feat_dim 13)")
        if cfg.dyn_base == "init":
            self.base_gain_v = nn.Parameter(torch.ones(J, 3))
            self.base_gain_a = nn.Parameter(torch.zeros(J, 3))

    @property
    def is_image_model(self) -> bool:
        return self.config.encoder == "vitpose"

    def trainable_parameters(self) -> list[nn.Parameter]:
        return [p for p in self.parameters() if p.requires_grad]

    def forward(self, batch: Mapping[str, torch.Tensor]) -> PVAOutput:
        valid = batch.get("valid")
        positions = batch.get("positions")
        enc = self.encoder(batch)
        B, L = enc.tokens.shape[:2]
        if valid is not None:
            valid = valid.to(device=enc.tokens.device, dtype=torch.bool)

        if not self.is_image_model:
            z = self.temporal(enc.tokens, valid, positions)
            assert isinstance(self.encoder, KeypointEncoder)
            feat, conf = batch["kp_feat"], batch["kp_conf"]
            low = (conf < self.encoder.conf_threshold) | ~torch.isfinite(feat[..., :2]).all(dim=-1)
            base = torch.where(low[..., None], torch.zeros_like(feat[..., :2]), torch.nan_to_num(feat[..., :2]))
            kp2d = self.kp_head(z, base)
            vel, acc = self.vel_head(z, valid, positions), self.acc_head(z, valid, positions)
            if self.config.dyn_base == "init":
                from ..features import ACC_BASE, ACC_SCALE, VEL_BASE, VEL_SCALE

                init = torch.nan_to_num(batch["init_feat"].to(vel.dtype))
                bv, ba = self.stats.normalize(init[..., VEL_BASE] / VEL_SCALE, init[..., ACC_BASE] / ACC_SCALE)
                # Learned per joint/axis gains: the init's smoothed acceleration is noisy (gain starts at
                # 0, measured: adding it whole made validation L_A worse than the mean), its velocity is good.
                vel = vel + self.base_gain_v * bv
                acc = acc + self.base_gain_a * ba
            return PVAOutput(
                kp2d=kp2d, vel=vel, acc=acc, vel_logstd=self.vel_head.last_logstd, acc_logstd=self.acc_head.last_logstd
            )

        fmap = enc.feature_map
        assert fmap is not None
        h, w = fmap.shape[-2:]
        x = self.in_proj(fmap.flatten(0, 1)).view(B, L, self.d_model, h, w)
        if self.config.temporal_mode == "spatial":
            seq = x.permute(0, 3, 4, 1, 2).reshape(B * h * w, L, self.d_model)
            v_rep = None if valid is None else valid.repeat_interleave(h * w, dim=0)
            p_rep = positions
            if positions is not None and positions.dim() == 2:
                p_rep = positions.repeat_interleave(h * w, dim=0)
            y = self.temporal(seq, v_rep, p_rep).view(B, h, w, L, self.d_model).permute(0, 3, 4, 1, 2)
        else:
            tok = x.mean(dim=(-2, -1))
            y = x + self.temporal(tok, valid, positions)[..., None, None]
        heatmaps = self.kp_head(y.flatten(0, 1))
        heatmaps = heatmaps.view(B, L, *heatmaps.shape[1:])
        if self.config.soft_argmax:
            kp2d, score = soft_argmax_decode(heatmaps, self.config.soft_argmax_beta)
        else:
            kp2d, score = argmax_decode(heatmaps)
        return PVAOutput(
            kp2d=kp2d,
            kp_score=score,
            heatmaps=heatmaps,
            vel=self.vel_head(y, valid, positions),
            acc=self.acc_head(y, valid, positions),
        )

    def denormalize(self, out: PVAOutput) -> PVAOutput:
        """Return a copy of ``out`` with vel in m/s and acc in m/s^2 (camera frame)."""
        if not out.normalized:
            return out
        vel, acc = self.stats.denormalize(out.vel, out.acc)
        return dataclasses.replace(out, vel=vel, acc=acc, normalized=False)

    def normalize_targets(
        self, vel: torch.Tensor | None, acc: torch.Tensor | None
    ) -> tuple[torch.Tensor | None, torch.Tensor | None]:
        """Physical targets (m/s, m/s^2) -> the network's normalized units."""
        return self.stats.normalize(vel, acc)


def count_parameters(model: nn.Module, trainable_only: bool = False) -> int:
    """Number of (trainable) parameters."""
    return sum(p.numel() for p in model.parameters() if p.requires_grad or not trainable_only)


__all__ = [
    "PVANetConfig",
    "PVAOutput",
    "TargetStats",
    "HeatmapHead",
    "KeypointRegressionHead",
    "DynamicsHead",
    "PVANet",
    "count_parameters",
]
