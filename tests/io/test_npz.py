"""The generic npz reader (io/npz.py) on bad files: zero K, 1e30 values, bad fps, non-rotations, too few
frames, text/bytes/object fields, centimetres, fuzzed fields.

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
    BAD_VALUES,
    FAST,
    FUZZ,
    T,
    _array,
    _read_or_input_error,
    case_decorator,
    npz_fields,
    run_case,
    write_npz,
)

# name -> build(tmp, marker) -> (argv, names the message must contain, output path or None)
CASES = {}
case = case_decorator(CASES)


@case("npz-K-zero")
def _(tmp, m):
    p = write_npz(tmp, K=np.zeros((T, 3, 3)))
    return ["refine", p, "-o", tmp / "o.npz", *FAST], [p, "'K'", "focal"], tmp / "o.npz"


@case("npz-body-pose-1e30")
def _(tmp, m):
    p = write_npz(tmp, body_pose=np.full((T, 69), 1e30))
    return ["refine", p, "-o", tmp / "o.npz", *FAST], [p, "body_pose"], tmp / "o.npz"


@case("npz-transl-1e300")
def _(tmp, m):
    p = write_npz(tmp, transl=np.full((T, 3), 1e300))
    return ["refine", p, "-o", tmp / "o.npz", *FAST], [p, "transl"], tmp / "o.npz"


@case("npz-transl-1e30-not-centimetres")
def _(tmp, m):
    p = write_npz(tmp, transl=np.full((T, 3), 1e30))
    return ["export", p, "--to", "bvh", "-o", tmp / "o.bvh"], [p, "transl", "implausible"], tmp / "o.bvh"


for _fps in (-30.0, 0.0, np.nan, np.inf):
    def _mk(fps):
        def build(tmp, m):
            p = write_npz(tmp, fps=np.float64(fps))
            return ["export", p, "--to", "amass", "-o", tmp / "o_amass.npz"], [p, "fps"], tmp / "o_amass.npz"
        return build
    CASES[f"npz-fps-{_fps}"] = _mk(_fps)


@case("npz-R-twice-rotation")
def _(tmp, m):
    p = write_npz(tmp, R_w2c=np.tile(2 * np.eye(3), (T, 1, 1)))
    return ["inspect", p], [p, "R_w2c", "not a rotation"], None


def test_centimetres_in_generic_npz_detected(tmp_path):
    from htd_refine.io.readers import read_input

    f = npz_fields()
    p = write_npz(tmp_path, transl=f["transl"] * 100)
    with pytest.warns(UserWarning, match="centimetres"):
        seq = read_input(p)
    np.testing.assert_allclose(seq.transl, f["transl"], rtol=1e-5)
    # a good input is left alone
    seq = read_input(write_npz(tmp_path, name="ok.npz"))
    np.testing.assert_allclose(seq.transl, f["transl"], rtol=1e-6)
    assert not any("centimetres" in n for n in seq.meta["notes"])


_NPZ_SHAPES = {k: np.shape(v) for k, v in npz_fields().items() if k not in ("family",)}


@FUZZ
@given(fields=st.fixed_dictionaries({k: _array(s) for k, s in _NPZ_SHAPES.items()}))
def test_fuzz_npz_reader(tmp_path_factory, fields):
    d = tmp_path_factory.mktemp("fz")
    f = npz_fields()
    f.update({k: v for k, v in fields.items() if v is not None})
    np.savez(d / "in.npz", **f)
    _read_or_input_error(d / "in.npz", format="npz")


# too few frames
for _n in (1, 2, 3):
    def _mk(n):
        def build(tmp, m):
            p = write_npz(tmp, n=n)
            return ["inspect", p], [p, "global_orient", f"{n} frame"], None
        return build
    CASES[f"npz-{_n}-frames"] = _mk(_n)


# a zero matrix and a reflection where a rotation belongs
for _kind, _R in BAD_ROTATIONS.items():
    def _mk(R):
        def build(tmp, m):
            p = write_npz(tmp, R_w2c=R)
            return ["inspect", p], [p, "R_w2c"], None
        return build
    CASES[f"npz-{_kind}-rotation"] = _mk(_R)


# text, bytes and object arrays where numbers belong
for _vk, _make in BAD_VALUES.items():
    for _field, _shape in (("global_orient", (T, 3)), ("transl", (T, 3)), ("fps", ()), ("K", (T, 3, 3)),
                           ("image_size", (2,)), ("family", None)):
        if _field == "family" and _vk == "text":
            continue

        def _mk(field, shape, make):
            def build(tmp, m):
                value = make(shape if shape is not None else ())
                p = tmp / "in.npz"
                f = npz_fields()
                f[field] = value
                np.savez(p, **f) if make is not BAD_VALUES["object"] else np.savez(p, **f, allow_pickle=True)
                return ["inspect", p], [p, field], None
            return build
        CASES[f"npz-{_field}-{_vk}"] = _mk(_field, _shape, _make)


@pytest.mark.parametrize("name", sorted(CASES))
def test_bad_input_case(name, tmp_path, capsys):
    run_case(CASES[name], tmp_path, capsys)
