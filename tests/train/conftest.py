"""Training tests run torch single-threaded: tiny ops are far faster so on a shared 2-core CPU."""

import pytest
import torch


@pytest.fixture(autouse=True)
def _one_torch_thread():
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)
