"""``--height M`` (issue 24, round 4): parsed by refine and batch alike, carried in BodyOptions, checked for library
callers before any work."""
import argparse

import pytest

from htd_refine.core.errors import InputError
from htd_refine.pipeline.options import BodyOptions, RefineJob, RefineOptions, options_from_cli
from htd_refine.pipeline.steps import precheck


def test_height_reaches_the_body_options_from_refine_and_batch():
    from htd_refine.commands import batch, refine

    assert options_from_cli({}).body.height is None
    for mod, argv in ((refine, ["x.pt", "-o", "o.npz"]), (batch, ["x.pt", "-o", "out"])):
        p = argparse.ArgumentParser()
        mod.add_arguments(p)
        a = p.parse_args([*argv, "--height", "1.82"])
        assert options_from_cli(vars(a)).body.height == pytest.approx(1.82), mod


@pytest.mark.parametrize("bad", [float("nan"), 0.0, -1.0, 2.9])
def test_a_library_callers_implausible_height_is_an_input_error(tmp_path, bad):
    src = tmp_path / "in.npz"
    src.write_bytes(b"")
    job = RefineJob(src, tmp_path / "o.npz", options=RefineOptions(body=BodyOptions(height=bad)))
    with pytest.raises(InputError, match=r"height.*\[1\.2, 2\.3\]"):
        precheck(job)
