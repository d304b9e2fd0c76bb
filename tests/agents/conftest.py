"""Shared set-up of the agent tests: one torch thread (the machine's cores are shared)."""

import pytest
import torch

torch.set_num_threads(1)


@pytest.fixture(autouse=True)
def _one_torch_thread():
    # DDPG(...) applies config.torch_threads; make sure nothing left more threads behind.
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(1)
