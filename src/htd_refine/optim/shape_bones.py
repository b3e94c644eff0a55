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


def _bone_targets(body, factors: dict, used: list) -> tuple[torch.Tensor, torch.Tensor]:
    """(target lengths (len(used),) m, the mean body's rest lengths L0 (len(BONES),) m), float64: the 2D
    factors ``factors["i-j"]`` of the ``used`` bones times the mean body's lengths."""
    f64 = torch.float64
    with torch.no_grad():
        L0 = _bone_lengths(_rest_coco(body, None)).to(f64)
    target = torch.tensor([factors[f"{BONES[b][0]}-{BONES[b][1]}"] for b in used], dtype=f64) * L0[used]
    return target, L0


__all__ = ["BONES"]
