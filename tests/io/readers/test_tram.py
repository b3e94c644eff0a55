"""The TRAM reader (io/readers/tram.py) on bad files: pickled code, non-rotations, bad focal lengths, too few
frames, fuzzed fields.

Each table case asserts, through ``htd_refine.cli.main``: exit code 2; no traceback; the message names the file
(or option) and the field; nothing written; every input unchanged; no code executed (tests/helpers/bad_inputs.py).
"""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given

from tests.helpers.bad_inputs import (
    BAD_ROTATIONS,
    FAST,
    FUZZ,
    Marker,
    T,
    _array,
    _read_or_input_error,
    case_decorator,
    run_case,
    write_tram,
)

# name -> build(tmp, marker) -> (argv, names the message must contain, output path or None)
CASES = {}
case = case_decorator(CASES)


@case("tram-camera-pickle")
def _(tmp, m):
    d = write_tram(tmp / "t")
    np.save(d / "camera.npy", np.array({"world_cam_R": Marker(m)}, dtype=object), allow_pickle=True)
    return ["refine", d, "-o", tmp / "o.npz", *FAST], ["camera.npy", "system"], tmp / "o.npz"


@case("tram-world-cam-R-3I")
def _(tmp, m):
    d = write_tram(tmp / "t", cam_changes={"world_cam_R": np.tile(3 * np.eye(3), (T, 1, 1)).astype(np.float32)})
    return ["inspect", d], ["camera.npy", "world_cam_R", "not a rotation"], None


@case("tram-pred-rotmat-2I")
def _(tmp, m):
    d = write_tram(tmp / "t", hps_changes={"pred_rotmat": np.tile(2 * np.eye(3), (T, 24, 1, 1)).astype(np.float32)})
    return ["inspect", d], ["hps_track_0.npy", "pred_rotmat", "not a rotation"], None


for _fv_name, _fv in (("empty", np.array([])), ("zero", np.float32(0.0)), ("negative", np.float32(-900.0)),
                      ("text", np.array("900"))):
    def _mk(fv):
        def build(tmp, m):
            d = write_tram(tmp / "t", cam_changes={"img_focal": fv})
            return ["inspect", d], ["camera.npy", "img_focal"], None
        return build
    CASES[f"tram-img-focal-{_fv_name}"] = _mk(_fv)


@FUZZ
@given(cam_R=_array((T, 3, 3)), cam_T=_array((T, 3)), focal=_array(()), rot=_array((T, 24, 3, 3)),
       trans=_array((T, 1, 3)), frame=_array((T,)))
def test_fuzz_tram_reader(tmp_path_factory, cam_R, cam_T, focal, rot, trans, frame):
    d = tmp_path_factory.mktemp("fz")
    cam = {k: v for k, v in (("world_cam_R", cam_R), ("world_cam_T", cam_T), ("img_focal", focal)) if v is not None}
    hps = {k: v for k, v in (("pred_rotmat", rot), ("pred_trans", trans), ("frame", frame)) if v is not None}
    write_tram(d, cam_changes=cam, hps_changes=hps)
    _read_or_input_error(d)


# too few frames
for _n in (1, 2, 3):
    def _mk(n):
        def build(tmp, m):
            d = write_tram(tmp / "t", n=n)
            return ["inspect", d], ["hps_track_0.npy", "frame", f"{n} frame"], None
        return build
    CASES[f"tram-{_n}-frames"] = _mk(_n)


# a zero matrix and a reflection where a rotation belongs
for _kind, _R in BAD_ROTATIONS.items():
    def _mk(R):
        def build(tmp, m):
            d = write_tram(tmp / "t", cam_changes={"world_cam_R": R.astype(np.float32)})
            return ["inspect", d], ["camera.npy", "world_cam_R"], None
        return build
    CASES[f"tram-camera-{_kind}-rotation"] = _mk(_R)


# a zero matrix and a reflection where a rotation belongs
for _kind, _R in BAD_ROTATIONS.items():
    def _mk(R):
        def build(tmp, m):
            rm = np.tile(np.eye(3), (T, 24, 1, 1))
            rm[:, 3] = R
            d = write_tram(tmp / "t", hps_changes={"pred_rotmat": rm.astype(np.float32)})
            return ["inspect", d], ["hps_track_0.npy", "pred_rotmat"], None
        return build
    CASES[f"tram-pose-{_kind}-rotation"] = _mk(_R)


@pytest.mark.parametrize("name", sorted(CASES))
def test_bad_input_case(name, tmp_path, capsys):
    run_case(CASES[name], tmp_path, capsys)
