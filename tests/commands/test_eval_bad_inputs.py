"""eval on bad files (commands/eval.py): --json onto a prediction, zero rotations, empty and object-array
predictions, centimetres, fuzzed fields.

Each table case asserts, through ``htd_refine.cli.main``: exit code 2; no traceback; the message names the file
(or option) and the field; nothing written; every input unchanged; no code executed (tests/helpers/bad_inputs.py).
"""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given

from tests.helpers.bad_inputs import (
    FUZZ,
    Marker,
    T,
    _array,
    case_decorator,
    run_case,
    run_main,
    write_eval,
)

# name -> build(tmp, marker) -> (argv, names the message must contain, output path or None)
CASES = {}
case = case_decorator(CASES)


@case("eval-json-is-pred")
def _(tmp, m):
    p, g = write_eval(tmp, "pred.npz"), write_eval(tmp, "gt.npz")
    return ["eval", "--pred", p, "--gt", g, "--json", p], ["--json", p], None


@case("eval-R-all-zero")
def _(tmp, m):
    p, g = write_eval(tmp, "pred.npz", R_w2c=np.zeros((T, 3, 3))), write_eval(tmp, "gt.npz")
    return ["eval", "--pred", p, "--gt", g, "--json", tmp / "m.json"], [p, "R_w2c"], tmp / "m.json"


@case("eval-empty-pred")
def _(tmp, m):
    p = tmp / "pred.npz"
    p.write_bytes(b"")
    g = write_eval(tmp, "gt.npz")
    return ["eval", "--pred", p, "--gt", g], [p], None


@case("eval-pred-object-array")
def _(tmp, m):
    g = write_eval(tmp, "gt.npz")
    p = tmp / "pred.npz"
    np.savez(p, joints_world=np.array([Marker(m)] * 3, dtype=object), allow_pickle=True)
    return ["eval", "--pred", p, "--gt", g], [p], None


def test_eval_predictions_in_centimetres(tmp_path, capsys):
    import json

    g = write_eval(tmp_path, "gt.npz")  # a person about 3.2 m from the world origin
    gt = np.load(g)["joints_world"]
    p = write_eval(tmp_path, "pred.npz", joints_world=gt * 100)  # the same motion in centimetres
    rc, err = run_main(["eval", "--pred", p, "--gt", g, "--json", tmp_path / "m.json"], capsys)
    assert rc == 0 and "centimetres" in err and "pred file" in err
    m = json.loads((tmp_path / "m.json").read_text())
    assert m["w_mpjpe"] < 1e-3 and m["pa_mpjpe"] < 1e-3  # identical once converted
    rc, err = run_main(["eval", "--pred", g, "--gt", g, "--json", tmp_path / "m2.json"], capsys)
    assert rc == 0 and "centimetres" not in err  # metres are left alone


@FUZZ
@given(joints=_array((T, 24, 3)), R=_array((T, 3, 3)), t=_array((T, 3)), fps=_array(()))
def test_fuzz_eval_loader(tmp_path_factory, joints, R, t, fps):
    from htd_refine.commands.eval import EvalInputError, _load

    d = tmp_path_factory.mktemp("fz")
    ch = {k: v for k, v in (("joints_world", joints), ("R_w2c", R), ("t_w2c", t), ("fps", fps)) if v is not None}
    p = write_eval(d, "pred.npz", **ch)
    try:
        out = _load(p, "pred")
    except EvalInputError:
        return
    for k, v in out.items():
        assert np.isfinite(np.asarray(v)).all(), k
    assert out["joints_world"].shape[0] >= 4


@pytest.mark.parametrize("name", sorted(CASES))
def test_bad_input_case(name, tmp_path, capsys):
    run_case(CASES[name], tmp_path, capsys)
