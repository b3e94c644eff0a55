"""The ground-truth cache survives a dataset copied again and follows a file edited in place;
PVA-Net evaluation retargets with the model's own training recipe."""
import os
import shutil
from types import SimpleNamespace

from htd_refine.bench.gt_cache import _file_key
from htd_refine.commands.train_pva import retarget_config


def test_key_ignores_path_and_mtime_but_not_bytes(tmp_path):
    a = tmp_path / "one" / "walk.bvh"
    a.parent.mkdir()
    a.write_bytes(b"HIERARCHY\nROOT Hips\n" * 50)
    b = tmp_path / "two" / "walk.bvh"
    b.parent.mkdir()
    shutil.copyfile(a, b)
    os.utime(b, (1_000_000, 1_000_000))  # a fresh copy: another folder, another mtime
    assert _file_key(a) == _file_key(b)
    b.write_bytes(b"HIERARCHY\nROOT Hips\n" * 49 + b"HIERARCHY\nROOT Hipz\n")  # same size, one byte changed
    assert _file_key(a) != _file_key(b)
    c = tmp_path / "one" / "run.bvh"  # same bytes, another clip name
    shutil.copyfile(a, c)
    assert _file_key(a) != _file_key(c)


def test_retarget_config_flags_then_recipe_then_defaults():
    none = SimpleNamespace(ik_iters=None, ik_smooth=None)
    d = retarget_config(none)
    assert (d.iters, d.w_smooth) == (400, 1e-3)
    r = retarget_config(none, {"ik_iters": 200, "ik_smooth": 0.01})
    assert (r.iters, r.root_iters, r.w_smooth) == (200, 33, 0.01)
    f = retarget_config(SimpleNamespace(ik_iters=120, ik_smooth=None), {"ik_iters": 200, "ik_smooth": 0.01})
    assert (f.iters, f.w_smooth) == (120, 0.01)  # a flag wins, the rest of the recipe stays
