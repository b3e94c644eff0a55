"""The cue loader (cues/cues.py, refine --cues) on bad files: object arrays, too few frames, text/bytes/object
fields, fuzzed fields.

Each table case asserts, through ``htd_refine.cli.main``: exit code 2; no traceback; the message names the file
(or option) and the field; nothing written; every input unchanged; no code executed (tests/helpers/bad_inputs.py).
"""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given

from htd_refine.core.errors import InputError
from tests.helpers.bad_inputs import (
    BAD_VALUES,
    FUZZ,
    Marker,
    T,
    _array,
    case_decorator,
    run_case,
    write_cues,
    write_npz,
)

# name -> build(tmp, marker) -> (argv, names the message must contain, output path or None)
CASES = {}
case = case_decorator(CASES)


@case("cues-object-array")
def _(tmp, m):
    src = write_npz(tmp)
    c = write_cues(tmp, kp2d=np.array([Marker(m)] * 3, dtype=object))
    return ["refine", src, "-o", tmp / "o.npz", "--cues", c, "--iters", "1", "--quiet"], [c, "kp2d"], tmp / "o.npz"


@FUZZ
@given(kp=_array((T, 17, 2)), conf=_array((T, 17)), vel=_array((T, 17, 3)), fps=_array(()))
def test_fuzz_cue_loader(tmp_path_factory, kp, conf, vel, fps):
    from htd_refine.cues.cues import load_cues_npz

    d = tmp_path_factory.mktemp("fz")
    ch = {k: v for k, v in (("kp2d", kp), ("kp2d_conf", conf), ("vel", vel), ("fps", fps)) if v is not None}
    p = write_cues(d, **ch)
    try:
        c = load_cues_npz(p)
    except InputError:
        return
    for name in ("kp2d", "kp2d_conf", "vel", "acc"):
        v = getattr(c, name)
        if v is not None:
            assert np.isfinite(np.asarray(v)[1:-1]).all()


# too few frames
for _n in (1, 2, 3):
    def _mk(n):
        def build(tmp, m):
            p = write_npz(tmp, n=n + 4)
            c = write_cues(tmp, n=n)
            return ["refine", p, "-o", tmp / "o.npz", "--cues", c, "--iters", "1", "--quiet"], [c], tmp / "o.npz"
        return build
    CASES[f"cues-{_n}-frames"] = _mk(_n)


# text, bytes and object arrays where numbers belong
for _vk, _make in BAD_VALUES.items():
    for _field, _shape in (("kp2d", (T, 17, 2)), ("vel", (T, 17, 3)), ("fps", ())):
        def _mk(field, shape, make):
            def build(tmp, m):
                src = write_npz(tmp)
                c = write_cues(tmp, **{field: make(shape)})
                return (
                    ["refine", src, "-o", tmp / "o.npz", "--cues", c, "--iters", "1", "--quiet"],
                    [c, field],
                    tmp / "o.npz",
                )
            return build
        CASES[f"cues-{_field}-{_vk}"] = _mk(_field, _shape, _make)


@pytest.mark.parametrize("name", sorted(CASES))
def test_bad_input_case(name, tmp_path, capsys):
    run_case(CASES[name], tmp_path, capsys)
