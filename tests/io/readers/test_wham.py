"""The WHAM reader (io/readers/wham.py) on bad files: pickled code, unreadable joblib files, too few
frames, fuzzed fields and bytes; a garbled second track does not block the good one.

Each table case asserts, through ``htd_refine.cli.main``: exit code 2; no traceback; the message names the file
(or option) and the field; nothing written; every input unchanged; no code executed (tests/helpers/bad_inputs.py).
"""
from __future__ import annotations

import os
import pickle
import warnings

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from htd_refine.core.errors import InputError
from tests.helpers.bad_inputs import (
    FAST,
    FUZZ,
    Marker,
    T,
    _array,
    _evil_wham,
    _read_or_input_error,
    case_decorator,
    run_case,
    wham_track,
    write_npz,
    write_tram,
    write_wham,
)

# name -> build(tmp, marker) -> (argv, names the message must contain, output path or None)
CASES = {}
case = case_decorator(CASES)


@case("wham-object-array-inspect")
def _(tmp, m):
    p = _evil_wham(tmp / "w", m)
    return ["inspect", p], [p, "object array"], None


@case("wham-object-array-refine")
def _(tmp, m):
    p = _evil_wham(tmp / "w", m)
    return ["refine", p, "-o", tmp / "o.npz", *FAST], [p], tmp / "o.npz"


@case("wham-object-array-export-template")
def _(tmp, m):
    src = write_npz(tmp)
    p = _evil_wham(tmp / "w", m)
    return ["export", src, "--to", "wham", "--template", p, "-o", tmp / "x.pkl"], [p], tmp / "x.pkl"


@case("wham-plain-pickle-global")
def _(tmp, m):
    (tmp / "w").mkdir()
    p = tmp / "w" / "wham_output.pkl"
    p.write_bytes(pickle.dumps({0: {"pose": Marker(m)}}))
    return ["inspect", p], [p, "system"], None


for _name, _bytes in {"empty": b"", "random": os.urandom(200), "truncated-zlib": b"\x78\x9c\x01\x02"}.items():
    def _mk(b):
        def build(tmp, m):
            (tmp / "w").mkdir()
            p = tmp / "w" / "wham_output.pkl"
            p.write_bytes(b)
            return ["inspect", p], [p, "not a readable"], None
        return build
    CASES[f"wham-{_name}"] = _mk(_bytes)


@case("wham-truncated-joblib")
def _(tmp, m):
    p = write_wham(tmp / "w")
    p.write_bytes(p.read_bytes()[:-40])
    return ["inspect", p], [p], None


@FUZZ
@given(pose=_array((T, 72)), trans=_array((T, 3)), pose_w=_array((T, 72)), frames=_array((T,)),
       cut=st.one_of(st.none(), st.integers(0, 2000)), flip=st.one_of(st.none(), st.integers(0, 2000)))
def test_fuzz_wham_reader(tmp_path_factory, pose, trans, pose_w, frames, cut, flip):
    d = tmp_path_factory.mktemp("fz")
    ch = {
        k: v
        for k, v in (("pose", pose), ("trans", trans), ("pose_world", pose_w), ("frame_ids", frames))
        if v is not None
    }
    p = write_wham(d, **ch)
    data = bytearray(p.read_bytes())
    if flip is not None and flip < len(data):
        data[flip] ^= 0xFF
    if cut is not None:
        data = data[:cut]
    p.write_bytes(bytes(data))
    _read_or_input_error(p)


@pytest.mark.parametrize("bad", [np.float64(3), "abc", np.array(["a", "b"]), None, {"x": 1}, [1, 2, "a"]])
def test_garbled_second_track_does_not_block_the_good_one(tmp_path, bad):
    from htd_refine.io.readers import read_input

    w = tmp_path / "w"
    w.mkdir()
    good = wham_track()
    (w / "wham_output.pkl").write_bytes(pickle.dumps({0: good, 1: dict(good, frame_ids=bad)}))
    d = write_tram(tmp_path / "t")
    np.save(d / "hps" / "hps_track_1.npy", np.array({"frame": bad}, dtype=object), allow_pickle=True)
    for src in (w / "wham_output.pkl", d):
        assert _read_or_input_error(src).meta["track"] == 0
        with pytest.raises(InputError):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                read_input(src, track=1)


# too few frames
for _n in (1, 2, 3):
    def _mk(n):
        def build(tmp, m):
            p = write_wham(tmp / "w", n=n)
            return ["inspect", p], [p, "pose_world", f"{n} frame"], None
        return build
    CASES[f"wham-{_n}-frames"] = _mk(_n)


@pytest.mark.parametrize("name", sorted(CASES))
def test_bad_input_case(name, tmp_path, capsys):
    run_case(CASES[name], tmp_path, capsys)
