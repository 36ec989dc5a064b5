"""Suite-wide test settings."""

from __future__ import annotations

import pytest
import torch


@pytest.fixture(autouse=True, scope="session")
def _one_thread():
    """One torch thread: the suite's small eager tensors are latency bound, and a second thread
    only spins against the other tests' processes on a 2-core machine."""
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


@pytest.fixture(autouse=True)
def _no_background_compiles(monkeypatch):
    """Eager single / vector envs in the suite (``CZ150_AOT=0``): no test starts a background
    compile or depends on what the user's cache holds. tests/envs/test_aot.py turns it on."""
    monkeypatch.setenv("CZ150_AOT", "0")
