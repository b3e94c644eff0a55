"""The GVHMR reader (io/readers/gvhmr.py) on bad files: pickled code, a zero K, 1e30 translations, too few
frames, text and object values, fuzzed fields.

Each table case asserts, through ``htd_refine.cli.main``: exit code 2; no traceback; the message names the file
(or option) and the field; nothing written; every input unchanged; no code executed (tests/helpers/bad_inputs.py).
"""
from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import given
from hypothesis import strategies as st

from tests.helpers.bad_inputs import (
    BAD_VALUES,
    FAST,
    FUZZ,
    Marker,
    T,
    _array,
    _read_or_input_error,
    case_decorator,
    run_case,
    write_gvhmr,
)

# name -> build(tmp, marker) -> (argv, names the message must contain, output path or None)
CASES = {}
case = case_decorator(CASES)


@case("gvhmr-torch-pickle")
def _(tmp, m):
    (tmp / "g").mkdir()
    p = tmp / "g" / "hmr4d_results.pt"
    torch.save({"smpl_params_global": Marker(m)}, p)
    return ["refine", p, "-o", tmp / "o.npz", *FAST], [p], tmp / "o.npz"


@case("gvhmr-K-zero")
def _(tmp, m):
    p = write_gvhmr(tmp / "g", K=np.zeros((3, 3)))
    return ["refine", p, "-o", tmp / "o.npz", *FAST], [p, "K_fullimg"], tmp / "o.npz"


@case("gvhmr-transl-1e30")
def _(tmp, m):
    p = write_gvhmr(tmp / "g", **{"smpl_params_global.transl": torch.full((T, 3), 1e30)})
    return ["inspect", p], [p, "transl"], None


@FUZZ
@given(field=st.sampled_from(["global_orient", "body_pose", "transl", "betas"]), sect=st.sampled_from(
    ["smpl_params_global", "smpl_params_incam"]), value=_array((T, 3)), K=_array((T, 3, 3)))
def test_fuzz_gvhmr_reader(tmp_path_factory, field, sect, value, K):
    d = tmp_path_factory.mktemp("fz")
    ch = (
        {}
        if value is None
        else {f"{sect}.{field}": torch.from_numpy(value) if value.dtype.kind in "fi" else value.tolist()}
    )
    if K is not None:
        ch["K_fullimg"] = torch.from_numpy(K) if K.dtype.kind in "fi" else K.tolist()
    write_gvhmr(d, **ch)
    _read_or_input_error(d / "hmr4d_results.pt")


# too few frames
for _n in (1, 2, 3):
    def _mk(n):
        def build(tmp, m):
            p = write_gvhmr(tmp / "g", n=n)
            return ["inspect", p], [p, "smpl_params_global", f"{n} frame"], None
        return build
    CASES[f"gvhmr-{_n}-frames"] = _mk(_n)


# text, bytes and object arrays where numbers belong
for _vk, _make in BAD_VALUES.items():
    for _field, _shape in (("smpl_params_global.transl", (T, 3)),):
        def _mk(field, shape, make):
            def build(tmp, m):
                v = make(shape).tolist() if make is not BAD_VALUES["object"] else make(shape)
                p = write_gvhmr(tmp / "g", **{field: v})
                return ["inspect", p], [p, field], None
            return build
        CASES[f"gvhmr-{_field}-{_vk}"] = _mk(_field, _shape, _make)


@pytest.mark.parametrize("name", sorted(CASES))
def test_bad_input_case(name, tmp_path, capsys):
    run_case(CASES[name], tmp_path, capsys)
