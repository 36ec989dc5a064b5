from __future__ import annotations

from pathlib import Path

import pytest
from _train_utils import run_train


@pytest.fixture(scope="session")
def smoke_run(tmp_path_factory) -> Path:
    """One RARL smoke run shared by the tests that only read its outputs."""
    run_dir = tmp_path_factory.mktemp("smoke_rarl")
    run_train("experiment=smoke", f"hydra.run.dir={run_dir}")
    return run_dir
