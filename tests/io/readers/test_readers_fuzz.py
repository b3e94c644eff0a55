"""Every reader (io/readers) on random bytes: InputError or a finite sequence, nothing else; the valid base
files of the fuzzing read (so the fuzzing perturbs something that works).
"""
from __future__ import annotations

from hypothesis import given
from hypothesis import strategies as st

from tests.helpers.bad_inputs import (
    FUZZ,
    _read_or_input_error,
    write_gvhmr,
    write_human3r,
    write_npz,
    write_tram,
    write_wham,
)


@FUZZ
@given(data=st.binary(max_size=400), fmt=st.sampled_from(["wham", "npz", "gvhmr", "tram"]))
def test_fuzz_random_bytes_every_reader(tmp_path_factory, data, fmt):
    d = tmp_path_factory.mktemp("fz")
    name = {"wham": "wham_output.pkl", "npz": "in.npz", "gvhmr": "hmr4d_results.pt", "tram": "camera.npy"}[fmt]
    if fmt == "tram":
        write_tram(d)
        (d / "hps" / "hps_track_0.npy").write_bytes(data)
    (d / name).write_bytes(data)
    _read_or_input_error(d if fmt == "tram" else d / name, format=fmt)


def test_fuzz_helpers_are_not_vacuous(tmp_path):
    """The valid base files read (so fuzzing perturbs something that works)."""
    assert _read_or_input_error(write_npz(tmp_path)) is not None
    assert _read_or_input_error(write_gvhmr(tmp_path / "g")) is not None
    assert _read_or_input_error(write_tram(tmp_path / "t")) is not None
    assert _read_or_input_error(write_wham(tmp_path / "w")) is not None
    assert _read_or_input_error(write_human3r(tmp_path / "h")) is not None
