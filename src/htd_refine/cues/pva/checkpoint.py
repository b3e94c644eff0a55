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
        "target_stats": {
            k: getattr(s, k).detach().cpu().clone() for k in ("vel_mean", "vel_std", "acc_mean", "acc_std")
        },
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


def _check_weights(path, flag: str, config, state, what: str) -> None:
    """``config`` builds a PVA-Net whose every parameter/buffer ``state`` holds, with the same shape, finite.

    The network is first built on the ``meta`` device (no memory), so a config asking for a huge network
    costs nothing; the real one is then no larger than the file's own tensors."""
    from ...core.errors import InputError

    try:
        cfg = PVANetConfig.from_dict(config)
        with torch.device("meta"):
            shapes = {k: tuple(v.shape) for k, v in PVANet(cfg).state_dict().items()}
    except Exception as e:  # a config that is not a dict, unknown keys, impossible sizes
        raise InputError(f"{path}: not a usable {what} ({flag}): field 'config': {_why(e)}") from None
    if not isinstance(state, dict):
        raise InputError(f"{path}: not a usable {what} ({flag}): its weights are not a dict of tensors")
    for k, shape in shapes.items():
        v = state.get(k)
        if not isinstance(v, torch.Tensor) or tuple(v.shape) != shape:
            got = (
                "missing"
                if v is None
                else (f"shape {tuple(v.shape)}" if isinstance(v, torch.Tensor) else type(v).__name__)
            )
            raise InputError(f"{path}: not a usable {what} ({flag}): weight {k!r} is {got}, the config needs {shape}")
        if v.is_floating_point() and not bool(torch.isfinite(v).all()):
            raise InputError(f"{path}: not a usable {what} ({flag}): weight {k!r} holds NaN or Inf")
    extra_keys = sorted(set(state) - set(shapes))
    if extra_keys:
        raise InputError(f"{path}: not a usable {what} ({flag}): unexpected weight {extra_keys[0]!r}")


def _why(e: BaseException) -> str:
    return " ".join((str(e) or e.__class__.__name__).split())[:200]


def check_model_file(path, flag: str = "--pva-model", need_ranges: bool = False) -> None:
    """A PVA-Net model file that loads safely and builds the network it describes; else an ``InputError`` naming
    the file, the option and the field (``need_ranges``: also the PCE reference ranges ``eval-pva`` needs)."""
    from ...core.errors import InputError
    from ...io.probe import load_torch

    ck = load_torch(path, f"PVA-Net model ({flag})")
    if not isinstance(ck, dict) or ck.get("format") != FORMAT:
        train_fmt = isinstance(ck, dict) and str(ck.get("format", "")).startswith("htd_refine.pva-train")
        raise InputError(
            f"{path}: not a PVA-Net model ({flag}; expected field 'format' {FORMAT!r})"
            + ("; this is a training checkpoint: finish the run with train-pva --resume" if train_fmt else "")
        )
    _check_weights(path, flag, ck.get("config"), ck.get("state_dict"), "PVA-Net model")
    if need_ranges:
        extra = ck.get("extra") if isinstance(ck.get("extra"), dict) else {}
        for k in ("vel_range", "acc_range"):
            try:
                r = torch.as_tensor(extra.get(k), dtype=torch.float64)
                ok = r.shape == (2,) and bool(torch.isfinite(r).all()) and bool(r[0] < r[1])  # (low, high)
            except Exception:
                ok = False
            if not ok:
                raise InputError(
                    f"{path}: PVA-Net model ({flag}) has no usable PCE reference range (field 'extra.{k}')"
                )
