"""htd_refine.pipeline: the typed job the CLI builds, the library call it makes, and the result it returns."""
from __future__ import annotations

import dataclasses
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from htd_refine.cli import build_parser, main
from htd_refine.core.errors import InputError
from htd_refine.pipeline import (
    CameraFacts,
    RefineJob,
    RefineOptions,
    RuntimeOptions,
    SolveOptions,
    job_from_cli,
    options_from_cli,
    refine_config,
    refine_file,
)
from tests.helpers.selfmade import gvhmr_folder

SRC = Path(__file__).resolve().parents[2] / "src"


@pytest.fixture(scope="module")
def gvhmr_pt(tmp_path_factory):
    return gvhmr_folder(tmp_path_factory.mktemp("gvhmr") / "run", n=30)


def _parse(*argv):
    parser, _ = build_parser()
    return parser.parse_args(["refine", *argv])


def test_cli_defaults_are_the_dataclass_defaults():
    job = job_from_cli(vars(_parse("in.npz", "-o", "out.npz")))
    # the only difference: the CLI sets the threads (auto: torch on 1, the solver's halves per core), the library
    # leaves torch's setting
    assert job == RefineJob("in.npz", "out.npz", options=RefineOptions(runtime=RuntimeOptions(threads="auto")))
    assert refine_config(job.options) == refine_config(RefineOptions())


def test_cli_flags_reach_typed_options_and_the_config():
    a = _parse("in.npz", "-o", "o.npz", "--wo-vel", "--no-postproc", "--ground", "y=0.1", "--camera-smoothing", "2",
               "--solver", "adam", "--iters", "7", "--track", "all", "--quiet", "--window", "off", "--cues", "none")
    o = options_from_cli(vars(a))
    assert (o.solve.use_vel, o.solve.use_acc, o.solve.postproc, o.solve.ground) == (False, True, False, 0.1)
    got = (o.solve.solver, o.solve.iters, o.solve.window, o.read.track, o.runtime.progress)
    assert got == ("adam", 7, "off", "all", False)
    cfg = refine_config(o)
    got = (cfg.energy.use_vel, cfg.postproc, cfg.solver.method, cfg.solver.iters, cfg.camera.smoothing, cfg.progress)
    assert got == (False, False, "adam", 7, 2.0, False)
    assert cfg.postproc_config.ground == 0.1
    assert not refine_config(options_from_cli(vars(_parse("i", "-o", "o", "--wo-vel-acc")))).energy.use_acc


def test_options_are_frozen_values():
    o = RefineOptions()
    with pytest.raises(dataclasses.FrozenInstanceError):
        o.solve.iters = 3  # type: ignore[misc]
    assert dataclasses.replace(o, solve=SolveOptions(iters=3)).solve.iters == 3 and o.solve.iters == 1500


def test_refine_file_matches_the_cli_bit_for_bit(gvhmr_pt, tmp_path, capsys):
    pt = gvhmr_pt
    fast = ["--cues", "none", "--quiet"]
    assert main(["refine", str(pt), "-o", str(tmp_path / "cli.npz"), *fast]) == 0
    printed = capsys.readouterr().out
    opts = options_from_cli(vars(_parse(str(pt), "-o", "x", *fast)))
    notes: list = []
    res = refine_file(RefineJob(pt, tmp_path / "api.npz", options=opts), log=notes.append)
    with np.load(tmp_path / "cli.npz") as a, np.load(tmp_path / "api.npz") as b:
        assert sorted(a.files) == sorted(b.files)
        for k in a.files:
            assert np.array_equal(a[k], b[k]), k
        assert np.array_equal(b["joints_world"], res.people[0].joints_world)
        source = str(b["camera_source"])
    # typed camera facts, the same the npz and the printed line carry
    assert isinstance(res.camera, CameraFacts) and res.camera.source == "from roots" == source
    assert res.camera.describe() in printed
    assert res.notes == notes  # every note went to log as it came, and is kept
    assert res.people[0].cues == "none" and res.report["cues"] == "none" and res.report["feet"]["reference"] == "input"


def test_in_memory_job_writes_nothing(gvhmr_pt):
    pt = gvhmr_pt
    before = sorted(p.name for p in pt.parent.parent.rglob("*"))
    res = refine_file(RefineJob(pt, options=RefineOptions(cues=dataclasses.replace(RefineOptions().cues, spec="none"),
                                                          runtime=RuntimeOptions(progress=False))))
    assert sorted(p.name for p in pt.parent.parent.rglob("*")) == before
    assert res.sequence.num_frames == 30 and np.isfinite(res.people[0].feet_world).all()
    assert res.metrics["frames"] == 30 and res.metrics["guard"] in ("ok", "fallback_init", "off")


def test_bad_job_raises_input_error_before_reading(tmp_path):
    with pytest.raises(InputError, match="latency"):
        opts = RefineOptions(solve=SolveOptions(stream=True, latency=0.0))
        refine_file(RefineJob(tmp_path / "nothing.npz", options=opts))
    with pytest.raises(InputError, match="--stream refines one track"):
        refine_file(RefineJob(tmp_path / "nothing", options=RefineOptions(
            read=dataclasses.replace(RefineOptions().read, track="all"), solve=SolveOptions(stream=True))))


def test_import_htd_refine_stays_light():
    code = ("import sys, htd_refine as h\nassert set(h.__all__) <= set(dir(h))\n"
            "h.RefineJob('x'); h.RefineOptions()\nprint('torch' in sys.modules, 'numpy' in sys.modules)")
    env = dict(os.environ, PYTHONPATH=f"{SRC}{os.pathsep}{os.environ.get('PYTHONPATH', '')}")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["False", "False"], out.stdout


def test_every_public_name_resolves():
    import htd_refine
    import htd_refine.pipeline as pipeline

    for mod in (htd_refine, pipeline):
        for name in mod.__all__:
            assert getattr(mod, name) is not None, name
    with pytest.raises(AttributeError):
        htd_refine.no_such_name  # noqa: B018
