import pytest
import torch


@pytest.fixture(autouse=True)
def one_torch_thread():
    """Small GPs run fastest on one thread, and CI machines are shared."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)
