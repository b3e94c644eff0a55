"""Body models: the open default skeleton and the SMPL family (user-supplied model files)."""
from __future__ import annotations

from typing import TYPE_CHECKING

from ..core.lazy import lazy_names
from .betas import betas_apply, rest_pelvis

if TYPE_CHECKING:  # loaded on first use (export runs without torch)
    from .base import BodyModel, BodyOutput

__all__ = ["BodyModel", "BodyOutput", "SkeletonBody", "betas_apply", "default_body", "forward_kinematics", "make_body",
           "rest_pelvis"]

#: Re-exported on first use (PEP 562): importing this package (e.g. for the numpy-only :mod:`.mesh` of
#: ``export --to glb``) must not import torch, which the body models need.
_LAZY = {"BodyModel": "base", "BodyOutput": "base", "forward_kinematics": "base", "SkeletonBody": "skeleton"}


__getattr__, __dir__ = lazy_names(__name__, _LAZY, globals(), __all__)


def make_body(kind: str = "skeleton", family: str = "smpl", model_path=None, **kw) -> BodyModel:
    """Build a body by name: ``"skeleton"`` (default, open) or ``"smpl"``/``"smplh"``/``"smplx"`` from
    ``model_path``."""
    if kind == "skeleton":
        from .skeleton import SkeletonBody

        return SkeletonBody(family=family, **kw)
    if kind in ("smpl", "smplh", "smplx"):
        if model_path is None:
            raise ValueError(
                f"body {kind!r} needs a model file (--body-model PATH); SMPL files are licence-gated and not shipped"
            )
        from .smpl import SMPLBody

        return SMPLBody(model_path, family=kind, **kw)
    raise ValueError(f"unknown body {kind!r}; expected skeleton, smpl, smplh or smplx")


def default_body(family: str, body=None) -> BodyModel:
    """``body`` if given, else the open :class:`SkeletonBody` of ``family`` (readers and writers)."""
    from .skeleton import SkeletonBody

    return body if body is not None else SkeletonBody(family)


def pose_sequence(body: BodyModel, seq, device=None, chunk: int = 4096) -> BodyOutput:
    """Forward kinematics of a :class:`~htd_refine.sequence.MotionSequence`'s world parameters (no grad)."""
    from dataclasses import fields

    import torch

    from .base import BodyOutput

    d = seq.torch(device=device or body.device, dtype=body.dtype)
    betas = d["betas"] if betas_apply(body, d["betas"]) else None
    T = int(d["global_orient"].shape[0])
    with torch.no_grad():  # in chunks: the forward's intermediates of an hour would be GBs
        if T <= chunk:
            return body(d["global_orient"], d["body_pose"], d["transl"], betas)
        parts = [
            body(d["global_orient"][s : s + chunk], d["body_pose"][s : s + chunk], d["transl"][s : s + chunk], betas)
            for s in range(0, T, chunk)
        ]
    return BodyOutput(**{f.name: torch.cat([getattr(o, f.name) for o in parts]) for f in fields(BodyOutput)})
