"""The Human3R reader (io/readers/human3r.py) on bad folders: non-rotations, a bad --orig-size, too few frames,
fuzzed fields.

Each table case asserts, through ``htd_refine.cli.main``: exit code 2; no traceback; the message names the file
(or option) and the field; nothing written; every input unchanged; no code executed (tests/helpers/bad_inputs.py).
"""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from tests.helpers.bad_inputs import (
    BAD_ROTATIONS,
    FUZZ,
    T,
    _array,
    _read_or_input_error,
    case_decorator,
    run_case,
    write_human3r,
)

# name -> build(tmp, marker) -> (argv, names the message must contain, output path or None)
CASES = {}
case = case_decorator(CASES)


@case("human3r-cam2world-5I")
def _(tmp, m):
    c = np.eye(4)
    c[:3, :3] *= 5
    d = write_human3r(tmp / "h", frame_changes={2: {"cam2world": c}})
    return ["inspect", d], ["000002.npz", "cam2world", "not a rotation"], None


for _w, _h in (("0", "0"), ("-1920", "1080")):
    def _mk(w, h):
        def build(tmp, m):
            d = write_human3r(tmp / "h")
            return ["inspect", d, "--orig-size", w, h], ["--orig-size", "image_size"], None
        return build
    CASES[f"human3r-orig-size-{_w}x{_h}"] = _mk(_w, _h)


@FUZZ
@given(frame=st.integers(0, T - 1), rv=_array((1, 53, 3)), tr=_array((1, 3)), c2w=_array((4, 4)), K=_array((3, 3)))
def test_fuzz_human3r_reader(tmp_path_factory, frame, rv, tr, c2w, K):
    d = tmp_path_factory.mktemp("fz")
    ch = {k: v for k, v in (("rotvec", rv), ("transl", tr), ("cam2world", c2w), ("intrinsics", K)) if v is not None}
    write_human3r(d, frame_changes={frame: ch})
    _read_or_input_error(d)


# too few frames
for _n in (1, 2, 3):
    def _mk(n):
        def build(tmp, m):
            d = write_human3r(tmp / "h", n=n)
            return ["inspect", d], ["smpl", f"{n} frame"], None
        return build
    CASES[f"human3r-{_n}-frames"] = _mk(_n)


# a zero matrix and a reflection where a rotation belongs
for _kind, _R in BAD_ROTATIONS.items():
    def _mk(R):
        def build(tmp, m):
            c = np.eye(4)
            c[:3, :3] = R[0]
            d = write_human3r(tmp / "h", frame_changes={0: {"cam2world": c}})
            return ["inspect", d], ["000000.npz", "cam2world"], None
        return build
    CASES[f"human3r-{_kind}-rotation"] = _mk(_R)


@pytest.mark.parametrize("name", sorted(CASES))
def test_bad_input_case(name, tmp_path, capsys):
    run_case(CASES[name], tmp_path, capsys)
