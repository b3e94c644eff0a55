"""Shared test set-up."""
import pytest
import torch


@pytest.fixture(autouse=True)
def one_torch_thread():
    # The tests' tensors are small: on a 2-core machine that is busy, one thread is much
    # faster than two (measured up to 10x), and results do not depend on thread count.
    from htd_refine.optim import blocktri_split

    n, halves = torch.get_num_threads(), blocktri_split.halves()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)
    blocktri_split.set_halves(halves)  # `--threads 2` in a test lets the solver split in two (process-wide)


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    """A skip for missing real data must say what it needs: the path below the data folder and HTD_REFINE_DATA
    (tests/helpers/data_skips.py); one that points into the data folder without both fails instead."""
    outcome = yield
    rep = outcome.get_result()
    if rep.skipped and isinstance(rep.longrepr, tuple) and len(rep.longrepr) == 3:
        from tests.helpers.data_skips import reason_problem

        reason = str(rep.longrepr[2])
        problem = reason_problem(reason)
        if problem:
            rep.outcome = "failed"
            rep.longrepr = f"data skip {problem}: {reason!r} (use tests.helpers.data_skips.needs)"
