"""htd_refine.data: where the optional real data is looked up."""
from htd_refine.data import ENV, data_dir, gvhmr_demo_outputs


def test_gvhmr_demo_outputs_sorted_and_only_gvhmr_results(tmp_path, monkeypatch):
    for name in ("gvhmr_demo2", "gvhmr_demo1", "tram_demo1"):
        (tmp_path / "hmr_outputs" / name).mkdir(parents=True)
        (tmp_path / "hmr_outputs" / name / "hmr4d_results.pt").write_bytes(b"")
    (tmp_path / "hmr_outputs" / "gvhmr_demo3").mkdir()  # a folder without the output file is not a demo
    found = gvhmr_demo_outputs(tmp_path)
    assert [p.parent.name for p in found] == ["gvhmr_demo1", "gvhmr_demo2"]
    monkeypatch.setenv(ENV, str(tmp_path))
    assert data_dir() == tmp_path and gvhmr_demo_outputs() == found
    assert gvhmr_demo_outputs(tmp_path / "missing") == []
