"""``refine --height M``: the subject's standing height fixes the open body's stature; recorded; bad values exit 2."""
from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from htd_refine.cli import main
from tests.helpers.shape_walk import floor_walk


@pytest.fixture(scope="module")
def walk_npz(tmp_path_factory):
    from htd_refine.io.npz import save_sequence_npz

    seq, _, _ = floor_walk(60)
    return save_sequence_npz(tmp_path_factory.mktemp("height") / "walk.npz", seq)


@pytest.mark.parametrize("bad", ["nan", "0", "-1.8", "3", "180", "tall"])
def test_implausible_height_is_exit_2_naming_the_option_and_range(walk_npz, tmp_path, capsys, bad):
    with pytest.raises(SystemExit) as e:
        main(["refine", str(walk_npz), "-o", str(tmp_path / "o.npz"), "--height", bad])
    err = capsys.readouterr().err
    assert e.value.code == 2 and "--height" in err and "Traceback" not in err, err
    assert "[1.2, 2.3]" in err or "metres" in err, err
    assert not (tmp_path / "o.npz").exists()


def test_height_fixes_the_stature_and_is_recorded(walk_npz, tmp_path, capsys):
    from htd_refine.body import SkeletonBody
    from htd_refine.optim.shape_height import standing_height

    n = torch.get_num_threads()
    try:
        rc = main(["refine", str(walk_npz), "-o", str(tmp_path / "o.npz"), "--report", str(tmp_path / "r.json"),
                   "--height", "1.85", "--quiet"])
    finally:
        torch.set_num_threads(n)
    out = capsys.readouterr().out
    assert rc == 0
    line = [s for s in out.splitlines() if s.startswith("shape:")]
    assert len(line) == 1 and "stature fixed to the given height 1.850 m" in line[0], out
    with np.load(tmp_path / "o.npz", allow_pickle=False) as z:
        betas, source = z["betas"], str(z["shape_source"])
        assert float(z["height_m"]) == 1.85
        assert np.isfinite(z["joints_world"]).all()
    assert abs(standing_height(SkeletonBody("smplx"), betas) - 1.85) < 2e-3
    assert source == "stature from the given height 1.850 m"
    rep = json.loads((tmp_path / "r.json").read_text())
    assert rep["shape"]["height_m"] == 1.85 and rep["shape"]["from"] == source
