"""`htd-refine eval` on .npz files written to tmp_path."""

import argparse
import json

import numpy as np
import pytest

from htd_refine.commands import eval as eval_cmd
from htd_refine.metrics import METRIC_KEYS


def _run(argv):
    parser = argparse.ArgumentParser()
    eval_cmd.add_arguments(parser)
    return eval_cmd.run(parser.parse_args(argv))


def _motion(T=150, J=24, seed=0):
    rng = np.random.default_rng(seed)
    joints = np.cumsum(0.01 * rng.normal(size=(T, J, 3)), axis=0)
    return {"joints_world": joints, "feet_world": joints[:, :4].copy()}


@pytest.fixture
def files(tmp_path):
    gt = _motion()
    pred = {k: v + 0.01 for k, v in gt.items()}
    pred["joints_world"] = pred["joints_world"] + 0.005 * np.random.default_rng(1).normal(size=gt["joints_world"].shape)
    np.savez(tmp_path / "pred.npz", **pred)
    np.savez(tmp_path / "gt.npz", **gt, R_w2c=np.tile(np.eye(3), (150, 1, 1)), t_w2c=np.zeros((150, 3)))
    return tmp_path


def test_eval_prints_table_and_writes_json(files, capsys):
    out = files / "m.json"
    assert _run(["--pred", str(files / "pred.npz"), "--gt", str(files / "gt.npz"), "--json", str(out)]) == 0
    stdout = capsys.readouterr().out
    for title in (
        "Jitter",
        "FS [mm]",
        "MPJVE [m/s]",
        "MPJAE [m/s^2]",
        "WA-MPJPE [mm]",
        "W-MPJPE",
        "RTE [%]",
        "PA-MPJPE",
    ):
        assert title in stdout
    data = json.loads(out.read_text())
    assert list(data)[:len(METRIC_KEYS)] == list(METRIC_KEYS)
    assert {"pen_freq", "pen_depth", "float_freq", "contact_height", "skate_ratio", "pops", "gt_fs"} <= set(data)
    assert all(isinstance(data[k], float) for k in METRIC_KEYS)
    assert [p.name for p in files.iterdir() if p.name.startswith(".")] == []  # no temp file left


def test_eval_json_null_for_missing_feet(tmp_path):
    gt = _motion()
    np.savez(tmp_path / "pred.npz", joints_world=gt["joints_world"] + 0.01)
    np.savez(tmp_path / "gt.npz", **gt)
    out = tmp_path / "m.json"
    assert _run(["--pred", str(tmp_path / "pred.npz"), "--gt", str(tmp_path / "gt.npz"), "--json", str(out)]) == 0
    assert json.loads(out.read_text())["fs"] is None


def test_eval_missing_field_names_file_and_field(tmp_path, capsys):
    gt = _motion()
    np.savez(tmp_path / "pred.npz", joints=gt["joints_world"])
    np.savez(tmp_path / "gt.npz", **gt)
    assert _run(["--pred", str(tmp_path / "pred.npz"), "--gt", str(tmp_path / "gt.npz")]) == 2
    err = capsys.readouterr().err
    assert "joints_world" in err and "pred.npz" in err and "Traceback" not in err


@pytest.mark.parametrize(
    "field, value, needle",
    [
        ("feet_world", np.zeros((150, 3, 3)), "feet_world"),
        ("R_w2c", np.zeros((150, 3, 3)), "t_w2c"),  # R without t
        ("joints_world", np.zeros((150, 24)), "joints_world"),
    ],
)
def test_eval_bad_fields(tmp_path, capsys, field, value, needle):
    gt = _motion()
    pred = dict(gt)
    pred[field] = value
    np.savez(tmp_path / "pred.npz", **pred)
    np.savez(tmp_path / "gt.npz", **gt)
    assert _run(["--pred", str(tmp_path / "pred.npz"), "--gt", str(tmp_path / "gt.npz")]) == 2
    assert needle in capsys.readouterr().err


def test_eval_length_mismatch_and_fps_from_file(tmp_path, capsys):
    gt = _motion()
    np.savez(tmp_path / "pred.npz", joints_world=gt["joints_world"][:100])
    np.savez(tmp_path / "gt.npz", **gt)
    assert _run(["--pred", str(tmp_path / "pred.npz"), "--gt", str(tmp_path / "gt.npz")]) == 2
    assert "length mismatch" in capsys.readouterr().err

    # fps stored in the file scales MPJVE linearly; --fps overrides it.
    np.savez(tmp_path / "p60.npz", joints_world=gt["joints_world"] * 1.1, fps=60.0)
    results = {}
    for name, extra in (("file", []), ("cli", ["--fps", "30"])):
        out = tmp_path / f"{name}.json"
        assert (
            _run(["--pred", str(tmp_path / "p60.npz"), "--gt", str(tmp_path / "gt.npz"), "--json", str(out)] + extra)
            == 0
        )
        results[name] = json.loads(out.read_text())
    assert results["file"]["mpjve"] == pytest.approx(2 * results["cli"]["mpjve"])


def test_eval_fps_disagreement_and_missing_file(tmp_path, capsys):
    gt = _motion()
    np.savez(tmp_path / "pred.npz", joints_world=gt["joints_world"], fps=60.0)
    np.savez(tmp_path / "gt.npz", joints_world=gt["joints_world"], fps=30.0)
    assert _run(["--pred", str(tmp_path / "pred.npz"), "--gt", str(tmp_path / "gt.npz")]) == 2
    assert "fps" in capsys.readouterr().err
    assert _run(["--pred", str(tmp_path / "nope.npz"), "--gt", str(tmp_path / "gt.npz")]) == 2
    assert "not found" in capsys.readouterr().err


def test_eval_feet_metrics_sunk_prediction(tmp_path, capsys):
    from tests.helpers.feet import walk

    gt = walk()
    sunk = gt.copy()
    sunk[..., 1] -= 0.03  # the whole prediction 3 cm under the floor
    np.savez(tmp_path / "gt.npz", joints_world=gt, feet_world=gt)
    np.savez(tmp_path / "pred.npz", joints_world=sunk, feet_world=sunk)
    out = tmp_path / "m.json"
    assert _run(["--pred", str(tmp_path / "pred.npz"), "--gt", str(tmp_path / "gt.npz"), "--json", str(out)]) == 0
    assert "pen_freq [%]" in capsys.readouterr().out
    d = json.loads(out.read_text())  # auto: against its own ground, a uniform world offset is no penetration
    assert d["pen_freq"] == 0.0 and d["contact_height"] < 2.0 and abs(d["ground_height"] + 0.03) < 0.003
    assert (
        _run(
            [
                "--pred",
                str(tmp_path / "pred.npz"),
                "--gt",
                str(tmp_path / "gt.npz"),
                "--ground",
                "y=0",
                "--json",
                str(out),
            ]
        )
        == 0
    )
    d = json.loads(out.read_text())  # against the floor at y = 0 it is 3 cm under
    assert d["pen_freq"] == 100.0 and abs(d["pen_depth"] - 30.0) < 2.0 and d["gt_pen_freq"] == 0.0
    assert d["float_freq"] == 0.0 and abs(d["contact_height"] - 30.0) < 2.0 and d["pops"] == 0.0
    assert _run(["--pred", str(tmp_path / "pred.npz"), "--gt", str(tmp_path / "gt.npz"), "--ground", "y=nan"]) == 2
    assert "--ground" in capsys.readouterr().err
