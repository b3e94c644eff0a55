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


def test_a_data_skip_reason_must_name_the_path_and_the_variable(tmp_path, monkeypatch):
    """tests/conftest.py fails a skip that points into the data folder without saying what it needs."""
    from htd_refine.data import missing_message
    from tests.helpers.data_skips import needs, reason_problem

    monkeypatch.setenv(ENV, str(tmp_path / "data"))
    good = needs("hmr_outputs/gvhmr_demo1/hmr4d_results.pt", what="the real GVHMR output")
    assert reason_problem(good) is None and str(tmp_path / "data" / "hmr_outputs") in good and ENV in good
    assert "no file or folder below it" in reason_problem(missing_message("real GVHMR output gvhmr_demo1"))
    assert "not HTD_REFINE_DATA" in reason_problem(f"needs {tmp_path / 'data' / 'mocap'}")
    assert reason_problem("no CUDA device") is None  # not about the data folder: a tool / device skip
    assert reason_problem("needs ../shared/data/mocap (docs/data.md)")  # the default folder, no variable
