"""Load a local Hugging Face ``transformers`` VitPose checkpoint into PVA-Net.

Never downloads: ``path`` is a local ``.safetensors`` / ``.bin`` / ``.pt`` file or a
folder containing ``model.safetensors`` or ``pytorch_model.bin``. ``.bin`` files are
read with ``torch.load(weights_only=True)``; safetensors needs the ``safetensors``
package.

Key mapping (HF ``VitPoseForPoseEstimation`` -> this package; ``{i}`` = layer):

====================================================================  =============================
HF key                                                                 ours (in ``ViTPoseEncoder``)
====================================================================  =============================
backbone.embeddings.patch_embeddings.projection.{weight,bias}          patch_embed.*
backbone.embeddings.position_embeddings  (1, 1+h*w, C)                 pos_embed (resized bicubically
                                                                       if the patch grid differs)
backbone.encoder.layer.{i}.layernorm_before.*                           blocks.{i}.layernorm_before.*
backbone.encoder.layer.{i}.attention.attention.{query,key,value}.*     blocks.{i}.attn.{query,key,value}.*
backbone.encoder.layer.{i}.attention.output.dense.*                    blocks.{i}.attn.out.*
backbone.encoder.layer.{i}.layernorm_after.*                            blocks.{i}.layernorm_after.*
backbone.encoder.layer.{i}.mlp.fc1.*  (alias: intermediate.dense.*)    blocks.{i}.fc1.*
backbone.encoder.layer.{i}.mlp.fc2.*  (alias: output.dense.*)          blocks.{i}.fc2.*
backbone.layernorm.*                                                    norm.*
head.{deconv1,batchnorm1,deconv2,batchnorm2,conv}.*                     PVANet.kp_head.* (same names)
====================================================================  =============================

The ``backbone.`` prefix is optional (a bare ``VitPoseBackbone`` state dict works).
Head keys load into a :class:`~.model.PVANet` image model's heatmap head when
``load_head`` is True (shapes must match: ``d_model`` = backbone width, classic
decoder). They are skipped when the target is a bare encoder, when
``load_head=False``, or for the "simple" decoder (``head.conv`` only, 3x3).
ViTPose++ mixture-of-experts keys (``mlp.experts.*``) are not supported.
Any other unmatched checkpoint key, any backbone weight left unset, or any
shape mismatch raises :class:`VitPoseLoadError` listing the keys.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping

import torch
import torch.nn.functional as F
from torch import nn

from .encoders import ViTPoseEncoder


class VitPoseLoadError(RuntimeError):
    """Raised when a checkpoint does not map cleanly onto the model."""


@dataclass
class VitPoseLoadReport:
    loaded: list[str] = field(default_factory=list)  # checkpoint keys that were copied
    skipped: list[str] = field(default_factory=list)  # checkpoint keys deliberately ignored


_LAYER_MAP = [
    (r"layernorm_before\.(weight|bias)", "layernorm_before.{}"),
    (r"layernorm_after\.(weight|bias)", "layernorm_after.{}"),
    (r"attention\.attention\.(query|key|value)\.(weight|bias)", "attn.{}.{}"),
    (r"attention\.output\.dense\.(weight|bias)", "attn.out.{}"),
    (r"mlp\.fc1\.(weight|bias)", "fc1.{}"),
    (r"intermediate\.dense\.(weight|bias)", "fc1.{}"),
    (r"mlp\.fc2\.(weight|bias)", "fc2.{}"),
    (r"output\.dense\.(weight|bias)", "fc2.{}"),
]
_HEAD_NAMES = ("deconv1", "batchnorm1", "deconv2", "batchnorm2", "conv")


def read_state_dict(path: str | os.PathLike[str]) -> dict[str, torch.Tensor]:
    """Read a local checkpoint file or HF model folder into a flat tensor dict."""
    p = Path(path)
    if p.is_dir():
        for name in ("model.safetensors", "pytorch_model.bin"):
            if (p / name).exists():
                p = p / name
                break
        else:
            raise FileNotFoundError(f"{path}: no model.safetensors or pytorch_model.bin")
    if not p.exists():
        raise FileNotFoundError(str(p))
    if p.suffix == ".safetensors":
        try:
            from safetensors.torch import load_file
        except ImportError as e:  # pragma: no cover - depends on the environment
            raise ImportError("reading .safetensors needs the 'safetensors' package (pip install safetensors)") from e
        return dict(load_file(str(p), device="cpu"))
    sd = torch.load(p, map_location="cpu", weights_only=True)
    if isinstance(sd, dict) and "state_dict" in sd and isinstance(sd["state_dict"], dict):
        sd = sd["state_dict"]
    if not isinstance(sd, dict):
        raise VitPoseLoadError(f"{p}: expected a state dict, got {type(sd).__name__}")
    return sd


def map_hf_key(key: str) -> tuple[str, str] | None:
    """HF key -> (``"encoder"`` | ``"head"``, our relative key), or None if unmatched."""
    k = key[len("backbone."):] if key.startswith("backbone.") else key
    if k == "embeddings.position_embeddings":
        return "encoder", "pos_embed"
    m = re.fullmatch(r"embeddings\.patch_embeddings\.projection\.(weight|bias)", k)
    if m:
        return "encoder", f"patch_embed.{m.group(1)}"
    m = re.fullmatch(r"layernorm\.(weight|bias)", k)
    if m:
        return "encoder", f"norm.{m.group(1)}"
    m = re.fullmatch(r"encoder\.layer\.(\d+)\.(.+)", k)
    if m:
        i, rest = m.group(1), m.group(2)
        for pat, fmt in _LAYER_MAP:
            mm = re.fullmatch(pat, rest)
            if mm:
                return "encoder", f"blocks.{i}." + fmt.format(*mm.groups())
        return None
    m = re.fullmatch(r"head\.(\w+)\.(\w+)", key)
    if m and m.group(1) in _HEAD_NAMES:
        return "head", f"{m.group(1)}.{m.group(2)}"
    return None


def _resize_pos_embed(pe: torch.Tensor, src_grid: tuple[int, int] | None, dst_grid: tuple[int, int]) -> torch.Tensor:
    """(1, 1+N, C) -> (1, 1+h*w, C), bicubic on the patch part; extra slot kept."""
    n_src = pe.shape[1] - 1
    if n_src == dst_grid[0] * dst_grid[1]:
        return pe
    if src_grid is None:
        # ViTPose is trained at 256x192 -> 16x12; fall back to that aspect if it fits.
        src_grid = (16, 12) if n_src == 192 else (int(n_src**0.5), int(n_src**0.5))
    if src_grid[0] * src_grid[1] != n_src:
        raise VitPoseLoadError(f"cannot infer patch grid of position_embeddings with {n_src} patches")
    C = pe.shape[-1]
    grid = pe[:, 1:].reshape(1, src_grid[0], src_grid[1], C).permute(0, 3, 1, 2).float()
    grid = F.interpolate(grid, size=dst_grid, mode="bicubic", align_corners=False)
    return torch.cat((pe[:, :1], grid.permute(0, 2, 3, 1).reshape(1, -1, C).to(pe.dtype)), dim=1)


def load_vitpose_hf(
    model: nn.Module,
    path: str | os.PathLike[str] | Mapping[str, torch.Tensor],
    load_head: bool = True,
    src_grid: tuple[int, int] | None = None,
) -> VitPoseLoadReport:
    """Copy HF VitPose weights into ``model`` (a :class:`PVANet` image model or a
    :class:`ViTPoseEncoder`) in place. ``path`` may also be an in-memory state dict.

    Args:
        load_head: also load ``head.*`` into ``PVANet.kp_head`` when present.
        src_grid: patch grid of the checkpoint's position embeddings if not 16x12.

    Returns:
        :class:`VitPoseLoadReport`. Raises :class:`VitPoseLoadError` on unmatched keys.
    """
    sd = dict(path) if isinstance(path, Mapping) else read_state_dict(path)
    if isinstance(model, ViTPoseEncoder):
        encoder, head = model, None
    elif isinstance(getattr(model, "encoder", None), ViTPoseEncoder):
        encoder = model.encoder  # type: ignore[assignment]
        head = getattr(model, "kp_head", None)
        if head is not None and not hasattr(head, "deconv1"):
            head = None
    else:
        raise VitPoseLoadError("model must be a ViTPoseEncoder or a PVANet with encoder='vitpose'")
    has_simple_head = "head.conv.weight" in sd and "head.deconv1.weight" not in sd

    enc_sd = encoder.state_dict()
    head_sd = head.state_dict() if head is not None else {}
    report = VitPoseLoadReport()
    unmatched: list[str] = []
    mismatched: list[str] = []
    new_enc: dict[str, torch.Tensor] = {}
    new_head: dict[str, torch.Tensor] = {}
    for key, val in sd.items():
        mapped = map_hf_key(key)
        if mapped is None:
            unmatched.append(key)
            continue
        part, ours = mapped
        if part == "head":
            if head is None or not load_head or has_simple_head:
                report.skipped.append(key)
                continue
            target, store = head_sd, new_head
        else:
            target, store = enc_sd, new_enc
            if ours == "pos_embed":
                val = _resize_pos_embed(val, src_grid, encoder.grid)
        if ours not in target:
            unmatched.append(key)
        elif tuple(target[ours].shape) != tuple(val.shape):
            mismatched.append(f"{key}: checkpoint {tuple(val.shape)} vs model {tuple(target[ours].shape)} ({ours})")
        else:
            store[ours] = val
            report.loaded.append(key)

    missing = sorted(set(enc_sd) - set(new_enc))
    if new_head:
        missing += sorted(f"kp_head.{k}" for k in set(head_sd) - set(new_head))
    problems = []
    if unmatched:
        hint = " (ViTPose++ MoE experts are unsupported)" if any(".experts." in k for k in unmatched) else ""
        problems.append(f"{len(unmatched)} unmatched checkpoint keys{hint}: {unmatched}")
    if mismatched:
        problems.append(f"{len(mismatched)} shape mismatches (wrong model size? use load_head=False for a d_model "
                        f"different from the backbone width): {mismatched}")
    if missing:
        problems.append(f"{len(missing)} model weights not provided by the checkpoint: {missing}")
    if problems:
        raise VitPoseLoadError("load_vitpose_hf failed:\n  " + "\n  ".join(problems))

    with torch.no_grad():
        for k, v in new_enc.items():
            enc_sd[k].copy_(v.to(enc_sd[k].dtype))
        for k, v in new_head.items():
            head_sd[k].copy_(v.to(head_sd[k].dtype))
    return report
