"""Sparse MP4 files with a large gap and a track header (video probing tests)."""
from __future__ import annotations

from pathlib import Path


# ---------------------------------------------------------------------------------------
# Item 9: the MP4 header is read by seeking (a 2 GB sparse file, a file of tkhd boxes)
# ---------------------------------------------------------------------------------------
def _box(typ: bytes, payload: bytes) -> bytes:
    import struct

    return struct.pack(">I4s", 8 + len(payload), typ) + payload


def _tkhd(w, h, rot=False):
    import struct

    m = [0, 65536, 0, -65536, 0, 0, 0, 0, 1 << 30] if rot else [65536, 0, 0, 0, 65536, 0, 0, 0, 1 << 30]
    return _box(
        b"tkhd", bytes(4) + bytes(20) + bytes(16) + struct.pack(">9i", *m) + struct.pack(">II", w << 16, h << 16)
    )


def sparse_mp4(path: Path, gap: int = 2 << 30, rot=False) -> Path:
    """ftyp, a ``gap``-byte mdat (sparse: no disk used), then moov > audio trak + video trak."""
    import struct

    with open(path, "wb") as f:
        f.write(_box(b"ftyp", b"isom" + bytes(4)))
        f.write(struct.pack(">I4sQ", 1, b"mdat", 16 + gap))
        f.seek(gap, 1)
        f.write(_box(b"moov", _box(b"mvhd", bytes(100)) + _box(b"trak", _tkhd(0, 0)) +
                     _box(b"trak", _tkhd(1280, 720, rot) + _box(b"mdia", bytes(30)))))
    return path
