"""Issue 27: `bench --camera-regime` (fast)."""
from __future__ import annotations

FPS = 30.0


def test_bench_unknown_camera_regime_is_a_clear_error(tmp_path, capsys):
    from htd_refine.cli import main

    assert main(["bench", "--mocap", str(tmp_path), "--camera-regime", "shaky", "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "shaky" in err and "orbit" in err and "Traceback" not in err
