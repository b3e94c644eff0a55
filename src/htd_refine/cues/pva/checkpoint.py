"""Save / load PVA-Net checkpoints (safe: ``torch.load(weights_only=True)`` only).

File layout (a plain dict)::

    {"format": "htd_refine.pva/1", "config": PVANetConfig.to_dict(),
     "state_dict": model.state_dict(),       # includes the TargetStats buffers
     "target_stats": {"vel_mean", "vel_std", "acc_mean", "acc_std"},  # (J, 3), m/s, m/s^2
     "extra": {...}}                          # e.g. PCE reference ranges, data provenance

``extra`` may contain only str/int/float/bool/None, lists/tuples/dicts of those
and tensors, so that it can be read back with ``weights_only=True``.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import torch

from ...io.atomic import atomic_path
from .model import PVANet, PVANetConfig

FORMAT = "htd_refine.pva/1"


def _check_plain(obj: Any, where: str = "extra") -> None:
    if obj is None or isinstance(obj, (str, int, float, bool, torch.Tensor)):
        return
    if isinstance(obj, (list, tuple)):
        for i, v in enumerate(obj):
            _check_plain(v, f"{where}[{i}]")
        return
    if isinstance(obj, dict):
        for k, v in obj.items():
            if not isinstance(k, (str, int)):
                raise TypeError(f"{where}: dict keys must be str or int, got {type(k).__name__}")
            _check_plain(v, f"{where}[{k!r}]")
        return
    raise TypeError(f"{where}: unsupported type {type(obj).__name__} (not loadable with weights_only=True)")


def save_model(path: str | os.PathLike[str], model: PVANet, extra: dict[str, Any] | None = None) -> Path:
    """Atomically write a checkpoint (:func:`htd_refine.io.atomic.atomic_path`: temporary beside it, then a rename)."""
    extra = dict(extra or {})
    _check_plain(extra)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    s = model.stats
    payload = {
        "format": FORMAT,
        "config": model.config.to_dict(),
        "state_dict": {k: v.detach().cpu() for k, v in model.state_dict().items()},
        "target_stats": {k: getattr(s, k).detach().cpu().clone() for k in ("vel_mean", "vel_std", "acc_mean", "acc_std")},
        "extra": extra,
    }
    with atomic_path(path, suffix=".pt") as tmp:  # the project's temporaries: mode kept, stale ones cleaned
        with open(tmp, "wb") as f:
            torch.save(payload, f)
            f.flush()
            os.fsync(f.fileno())
    return path


def load_checkpoint(path: str | os.PathLike[str], map_location: str | torch.device = "cpu") -> dict[str, Any]:
    """Read the raw checkpoint dict (weights_only=True)."""
    ckpt = torch.load(Path(path), map_location=map_location, weights_only=True)
    if not isinstance(ckpt, dict) or ckpt.get("format") != FORMAT:
        raise ValueError(f"{path}: not a PVA-Net checkpoint (expected format {FORMAT!r})")
    return ckpt


def load_model(path: str | os.PathLike[str], map_location: str | torch.device = "cpu") -> tuple[PVANet, dict[str, Any]]:
    """Rebuild the model from its stored config and weights.

    Returns ``(model in eval mode, extra)``.
    """
    ckpt = load_checkpoint(path, map_location)
    model = PVANet(PVANetConfig.from_dict(ckpt["config"]))
    model.load_state_dict(ckpt["state_dict"], strict=True)
    model.to(map_location if not isinstance(map_location, dict) else "cpu")
    model.eval()
    return model, dict(ckpt.get("extra", {}))
