"""The benchmark runner on tiny synthetic clips: JSON layout, finiteness, determinism, tables."""
import json
import math

import numpy as np
import pytest

from htd_refine.bench.retarget import gt_from_params, synthetic_walk_params
from htd_refine.bench.runner import ALL_METHODS, BenchConfig, crop_gt, run_benchmark
from htd_refine.bench.tables import format_markdown, format_text, paper_tables
from htd_refine.body.skeleton import SkeletonBody
from htd_refine.metrics import METRIC_KEYS


@pytest.fixture(scope="module")
def body():
    return SkeletonBody(family="smplx")


def _walk(body, T, seed, name):
    go, bp, tr = synthetic_walk_params(T, 30.0, np.random.default_rng(seed))
    g = gt_from_params(body, go, bp, tr, 30.0, name=name)
    g.source = f"synthetic://{name}"
    return g


@pytest.fixture(scope="module")
def pools(body):
    test = [_walk(body, 48, 1, "test_a"), _walk(body, 40, 2, "test_b")]
    train = [_walk(body, 40, 3, "train_a")]
    return test, train


def _cfg(**kw):
    base = dict(scenes=("static", "moving"), inits=("tram", "gvhmr"), methods=ALL_METHODS, ablation_inits=("tram",),
                seed=7, iters=6, max_frames=44, min_frames=20, progress=False)
    base.update(kw)
    return BenchConfig(**base)


@pytest.fixture(scope="module")
def result(body, pools):
    return run_benchmark(*pools, _cfg(), body=body)


def test_json_structure_and_finite(result):
    json.dumps(result, allow_nan=False)  # strict JSON: no NaN/Inf anywhere
    assert set(result) == {"tram", "gvhmr", "_meta"}
    for init in ("tram", "gvhmr"):
        assert set(result[init]) == {"static/roots", "moving/roots"}
        for scene, block in result[init].items():
            want = set(ALL_METHODS) if init == "tram" else {"init", "traj_filter", "savgol", "one_euro", "htd_refine"}
            assert set(block) == want
            for m, vals in block.items():
                assert set(METRIC_KEYS) <= set(vals)
                for k, v in vals.items():
                    if k in ("fs", "float_freq", "contact_height") and v is None:  # a walk with no GT contact at all
                        continue
                    assert v is not None and math.isfinite(v), (init, scene, m, k)
    meta = result["_meta"]
    assert meta["seed"] == 7 and len(meta["clips"]) == 2 and meta["clips"][0]["frames"] == 44  # cropped
    fp = meta["filter_params"]["tram"]["moving/roots"]
    assert {"savgol", "one_euro"} <= set(fp) and "window" in fp["savgol"] and "min_cutoff" in fp["one_euro"]
    assert meta["machine"]["nproc"] >= 1 and meta["wall_time_s"] > 0


def test_methods_change_the_motion(result):
    b = result["tram"]["moving/roots"]
    assert b["traj_filter"]["jitter"] < b["init"]["jitter"]
    assert b["htd_refine"] != b["init"]


def test_deterministic_under_seed(body, pools, result):
    again = run_benchmark(*pools, _cfg(), body=body)
    strip = lambda r: {k: v for k, v in r.items() if k != "_meta"}  # noqa: E731
    assert json.dumps(strip(again), sort_keys=True) == json.dumps(strip(result), sort_keys=True)
    other = run_benchmark(*pools, _cfg(seed=8, methods=("init",)), body=body)
    assert other["tram"]["moving/roots"]["init"] != result["tram"]["moving/roots"]["init"]


def test_refuses_shared_clips(body, pools):
    test, _ = pools
    with pytest.raises(ValueError, match="share"):
        run_benchmark(test, [test[0]], _cfg(methods=("init",)), body=body)


def test_crop_is_central(pools):
    g = pools[0][0]
    c = crop_gt(g, 20)
    assert c.num_frames == 20 and np.allclose(c.joints, g.joints[14:34])


def test_tables_layout(result):
    txt = format_text(result, "moving/roots", ["tram", "gvhmr"], ["init", "traj_filter", "htd_refine"], "Table 1")
    lines = txt.splitlines()
    assert lines[0] == "Table 1"
    header = lines[2]
    for col in (
        "Jitter (10 m/s^3)",
        "FS (mm)",
        "MPJVE (m/s)",
        "MPJAE (m/s^2)",
        "WA-MPJPE (mm)",
        "W-MPJPE (mm)",
        "RTE (%)",
        "PA-MPJPE (mm)",
    ):
        assert col in header
    assert header.index("Jitter") < header.index("FS") < header.index("PA-MPJPE")
    rows = [ln for ln in lines if ln.startswith(("TRAM", "GVHMR"))]
    assert [r.split("  ")[0].strip() for r in rows] == [
        "TRAM-like", "TRAM-like + Traj-Filter (σ=3)", "TRAM-like + HTD-Refine",
        "GVHMR-like", "GVHMR-like + Traj-Filter (σ=3)", "GVHMR-like + HTD-Refine"]
    assert all(len(r.split()) >= 9 for r in rows)
    md = format_markdown(result, "static/roots", ["tram"], ["init", "htd_refine"])
    assert md.splitlines()[0].startswith("| Model | Jitter (10 m/s^3) |") and md.count("\n") == 3
    allt = paper_tables(result)
    assert "Table 1-style" in allt and "Table 2-style" in allt and "Table 4-style ablation: TRAM-like" in allt
    assert "HTD-Refine (w/o vel, w/o acc)" in allt


def test_command_end_to_end(body, pools, tmp_path, monkeypatch, capsys):
    """``htd-refine bench`` through the CLI parser, data loading replaced by the synthetic pools."""
    from htd_refine.cli import build_parser
    from htd_refine.commands import bench as cmd

    monkeypatch.setattr(cmd, "load_pools", lambda args, *a, **k: pools)
    parser, handlers = build_parser()
    out = tmp_path / "bench.json"
    args = parser.parse_args(["bench", "--mocap", str(tmp_path), "--quick", "--iters", "3", "--init", "tram",
                              "--scenes", "moving", "--json", str(out), "--no-progress", "--seed", "3",
                              "--plots", str(tmp_path / "plots"), "--plot-clips", "1"])
    assert handlers["bench"].run(args) == 0
    printed = capsys.readouterr().out
    assert (
        "Table 1-style: moving camera" in printed
        and "exact camera" in printed
        and "SLAM camera" in printed
        and "TRAM-like + HTD-Refine" in printed
    )
    res = json.loads(out.read_text())
    assert set(res["tram"]) == {"moving/roots", "moving/exact", "moving/slam"}
    assert set(res["tram"]["moving/exact"]) == {
        "init",
        "traj_filter",
        "savgol",
        "one_euro",
        "htd_refine",
    }  # quick: no ablations
    assert res["_meta"]["config"]["iters"] == 3 and res["_meta"]["seed"] == 3
    assert len(list((tmp_path / "plots").glob("*.png"))) == 3  # one clip, three camera sources
    # Reusing the tuned filter parameters gives the same numbers without tuning.
    args2 = parser.parse_args(
        [
            "bench",
            "--mocap",
            str(tmp_path),
            "--quick",
            "--iters",
            "3",
            "--init",
            "tram",
            "--scenes",
            "moving",
            "--json",
            str(tmp_path / "b2.json"),
            "--no-progress",
            "--seed",
            "3",
            "--filter-params",
            str(out),
        ]
    )
    assert handlers["bench"].run(args2) == 0
    res2 = json.loads((tmp_path / "b2.json").read_text())
    assert res2["tram"] == res["tram"]


def test_command_bad_input(tmp_path):
    from htd_refine.cli import build_parser
    from htd_refine.core.errors import InputError

    parser, handlers = build_parser()
    args = parser.parse_args(["bench", "--mocap", str(tmp_path / "nope"), "--quick", "--no-progress"])
    with pytest.raises(InputError, match="does not exist"):
        handlers["bench"].run(args)
    args = parser.parse_args(["bench", "--mocap", str(tmp_path), "--methods", "init,bogus", "--no-progress"])
    with pytest.raises(InputError, match="bogus"):
        handlers["bench"].run(args)
    args = parser.parse_args(["bench", "--mocap", str(tmp_path), "--test-subsets", "a,b", "--train-subsets", "b"])
    with pytest.raises(InputError, match="share"):
        handlers["bench"].run(args)


def test_spread_round_robin():
    from htd_refine.commands.bench import _spread

    assert _spread([[1, 2, 3], ["a", "b"]], 4) == [1, "a", 2, "b"]
    assert _spread([[1], []], 5) == [1]


def test_camera_sources(body, pools):
    """exact: the init carries the true camera; slam: drifted and layout-scaled; the in-camera errors are shared."""
    from htd_refine.bench.runner import make_scene_for, simulate_init
    from htd_refine.optim.camera import FROM_ROOTS, GIVEN

    gt = pools[0][0]
    scene = make_scene_for(gt, "moving", 7, 0)
    seqs = {s: simulate_init(gt, scene, "tram", 7, 0, body, s) for s in ("roots", "exact", "slam")}
    assert seqs["roots"].meta["camera"] == FROM_ROOTS and seqs["exact"].meta["camera"] == GIVEN
    np.testing.assert_allclose(seqs["exact"].R_w2c, scene.R_w2c, atol=1e-6)
    np.testing.assert_array_equal(seqs["exact"].body_pose, seqs["roots"].body_pose)  # same HMR errors
    s = seqs["slam"].meta["camera_scale"]
    assert 0.7 <= s <= 1.3 and seqs["slam"].meta["camera"] == GIVEN
    # the SLAM layout: camera path scaled by s about the first camera (plus a slow drift of a few cm)
    C = lambda q: -np.einsum("tji,tj->ti", q.R_w2c.astype(float), q.t_w2c.astype(float))  # noqa: E731
    ce, cs = C(seqs["exact"]), C(seqs["slam"])
    ratio = np.linalg.norm(cs[-1] - cs[0]) / np.linalg.norm(ce[-1] - ce[0])
    assert ratio == pytest.approx(s, rel=0.1)
    res = run_benchmark(*pools, _cfg(camera_sources=("roots", "exact", "slam"), inits=("gvhmr",), scenes=("moving",),
                                     methods=("init", "htd_refine")), body=body)
    assert set(res["gvhmr"]) == {"moving/roots", "moving/exact", "moving/slam"}
    assert {c["camera_source"] for c in res["_meta"]["per_clip"]} == {"roots", "exact", "slam"}
    info = [c["refine"]["htd_refine"] for c in res["_meta"]["per_clip"] if c["camera_source"] == "exact"]
    assert all(i["camera_source"] == GIVEN and i["camera_smoothing_sigma_frames"] == 0.0 for i in info)
