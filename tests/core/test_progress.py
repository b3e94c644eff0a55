"""core.progress: plain periodic lines off a terminal (logs, CI, batch workers), lazy values."""
from htd_refine.core.progress import Progress


def test_not_a_tty_prints_plain_lines_every_period_and_calls_info_lazily(capsys):
    calls = []

    def info():
        calls.append(1)
        return {"E": 2.5}

    p = Progress(True, 100, "job", every_s=3600.0)  # stderr is captured: not a tty
    for it in range(50):
        p.update(it, info)
    p.close()
    err = capsys.readouterr().err
    # the first step at once, then nothing within the period: info evaluated only for that line
    assert err.splitlines() == ["job: iteration 0 E=2.5"] and calls == [1]
    p = Progress(True, 100, "job", every_s=0.0)
    for it in range(3):
        p.update(it, info, refresh=False)
    err = capsys.readouterr().err
    assert err.splitlines() == ["job: iteration 0 E=2.5", "job: iteration 1 E=2.5", "job: iteration 2 E=2.5"]
    assert "\r" not in err and len(calls) == 4


def test_disabled_prints_nothing(capsys):
    p = Progress(False, 10, "job", every_s=0.0)
    p.update(0, {"E": 1.0})
    p.close()
    assert capsys.readouterr().err == ""


def test_advance_counts_and_prints_rate_lines_off_a_tty(capsys):
    p = Progress(True, 4, "render", every_s=0.0, unit="frame")
    for _ in range(2):
        p.advance()
    p.close()
    lines = capsys.readouterr().err.splitlines()
    assert [ln.split(" (")[0] for ln in lines] == ["render: 1/4 frames", "render: 2/4 frames"]
    assert all(ln.endswith("frames/s)") for ln in lines) and p.n == 2
