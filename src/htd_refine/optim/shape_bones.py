"""The bones the shape estimate measures and the rest-pose lengths it fits (shared by :mod:`.shape` and
:mod:`.shape_height`)."""
from __future__ import annotations

from typing import Optional

import torch

#: COCO-17 index pairs measured (both ends must be confident).
BONES = (
    (5, 7), (7, 9), (6, 8), (8, 10),        # upper arms, forearms
    (11, 13), (13, 15), (12, 14), (14, 16),  # thighs, shins
    (5, 6), (11, 12), (5, 11), (6, 12),      # shoulder width, hip width, torso sides
)


def _rest_coco(body, betas: Optional[torch.Tensor]) -> torch.Tensor:
    dt, dev = body.dtype, body.device
    z = torch.zeros(1, 3, dtype=dt, device=dev)
    out = body(z, torch.zeros(1, 69 if getattr(body, "family", "smpl") == "smpl" else 63, dtype=dt, device=dev), z,
               None if betas is None else betas.reshape(1, -1).to(dt))
    return out.coco17[0]


def _bone_lengths(coco: torch.Tensor) -> torch.Tensor:
    i = torch.tensor([b[0] for b in BONES], device=coco.device)
    j = torch.tensor([b[1] for b in BONES], device=coco.device)
    return (coco[..., i, :] - coco[..., j, :]).norm(dim=-1)


__all__ = ["BONES"]
