"""Probing files without trusting them: a safe ``torch.load`` and the image size of a video beside an input.

Errors are :class:`~htd_refine.core.errors.InputError` naming the file; the MP4 reader
never decodes and reads a few hundred bytes whatever the file's size.
"""
from __future__ import annotations

import struct
from pathlib import Path
from typing import Optional, Union

from ..core.errors import InputError


def load_torch(path, what: str = "torch file"):
    """``torch.load(weights_only=True)`` that also admits NumPy arrays (WHAM saves them); errors name the file."""
    import pickle

    import torch

    from ..core.safe_pickle import SAFE_GLOBALS

    path = Path(path)
    if not path.exists():
        raise InputError(f"{path}: no such file")
    if path.is_dir():
        raise InputError(f"{path}: is a folder, expected a {what}")
    allowed = [v for (mod, _), v in SAFE_GLOBALS.items() if mod.startswith("numpy")]
    try:
        with torch.serialization.safe_globals(allowed):
            return torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as e:
        msg = str(e).split("WeightsUnpickler error:")[-1].strip().splitlines()[0]
        raise InputError(
            f"{path}: refusing to load {what}: it needs objects beyond tensors and arrays ({msg})"
        ) from None
    except Exception as e:  # truncated zip, not a torch file, empty file
        from ..core.errors import short_reason

        msg = short_reason(str(e).splitlines()[0], 160) if str(e) else ""
        raise InputError(f"{path}: not a readable {what} ({e.__class__.__name__}: {msg})") from None


#: boxes an MP4 header walk visits at most (real files have tens; a file of tiny boxes stops here)
MP4_MAX_BOXES = 4096


def mp4_size(path) -> Optional[tuple[int, int]]:
    """Display (width, height) of an MP4/MOV from its first video ``tkhd`` box, no decoding; None if unreadable.

    The boxes ``moov`` > ``trak`` > ``tkhd`` are found by seeking from box header to box header (a few
    hundred bytes read whatever the file's size, at most :data:`MP4_MAX_BOXES` boxes); anything but a regular
    file (a FIFO, a device) is not opened. A 90°/270° rotation matrix (phone portrait videos) swaps the two.
    """
    import os
    import stat

    try:
        st = os.stat(path)
        if not stat.S_ISREG(st.st_mode):
            return None
        with open(path, "rb") as f:
            return _tkhd_size(f, st.st_size)
    except (OSError, struct.error):
        return None


def _mp4_boxes(f, start: int, end: int, budget: list):
    """(type, content start, end) of the boxes in ``[start, end)``, read by seeking."""
    pos = start
    while pos + 8 <= end and budget[0] > 0:
        budget[0] -= 1
        f.seek(pos)
        hdr = f.read(8)
        if len(hdr) < 8:
            return
        size, typ = struct.unpack(">I4s", hdr)
        head = 8
        if size == 1:  # 64-bit size
            ext = f.read(8)
            if len(ext) < 8:
                return
            size, head = struct.unpack(">Q", ext)[0], 16
        elif size == 0:  # to the end of the file (or the parent)
            size = end - pos
        if size < head or pos + size > end:
            return
        yield typ, pos + head, pos + size
        pos += size


def _tkhd_size(f, file_size: int) -> Optional[tuple[int, int]]:
    budget = [MP4_MAX_BOXES]
    for typ, a, b in _mp4_boxes(f, 0, file_size, budget):
        if typ != b"moov":
            continue
        for t2, a2, b2 in _mp4_boxes(f, a, b, budget):
            if t2 != b"trak":
                continue
            for t3, a3, b3 in _mp4_boxes(f, a2, b2, budget):
                if t3 != b"tkhd":
                    continue
                f.seek(a3)
                box = f.read(min(b3 - a3, 104))
                if not box:
                    continue
                o = 4 + (32 if box[0] == 1 else 20) + 16  # version/flags, times and ids, reserved/layer/volume
                if len(box) < o + 44:
                    continue
                m = struct.unpack(">9i", box[o : o + 36])
                w, h = (v / 65536.0 for v in struct.unpack(">II", box[o + 36 : o + 44]))
                if w >= 1 and h >= 1:  # the first video track (audio tracks have no size)
                    if m[0] == 0 and abs(m[1]) == 65536:
                        w, h = h, w
                    return int(round(w)), int(round(h))
    return None


def image_size_near(folder: Union[str, Path]) -> Optional[tuple[tuple[int, int], str]]:
    """(width, height) and the file it came from: an MP4/MOV in ``folder``; else None."""
    folder = Path(folder)
    if not folder.is_dir():
        return None
    for pat in ("*.mp4", "*.MP4", "*.mov", "*.MOV"):
        for f in sorted(folder.glob(pat)):
            size = mp4_size(f)
            if size:
                return size, str(f)
    return None
