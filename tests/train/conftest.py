"""Training tests run torch single-threaded: tiny ops are far faster so on a shared 2-core CPU."""

import pytest

from tests.conftest import single_torch_thread


@pytest.fixture(autouse=True)
def _one_torch_thread():
    with single_torch_thread():
        yield
