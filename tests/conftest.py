"""Shared test set-up."""
import pytest
import torch


@pytest.fixture(autouse=True)
def one_torch_thread():
    # The tests' tensors are small: on a 2-core machine that is busy, one thread is much
    # faster than two (measured up to 10x), and results do not depend on thread count.
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)
