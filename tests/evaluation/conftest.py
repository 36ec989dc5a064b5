from __future__ import annotations

from pathlib import Path

import pytest
import torch
from _eval_utils import run_script


@pytest.fixture(scope="session")
def smoke_run(tmp_path_factory) -> Path:
    """A RARL smoke run (aircraft + adversary policies) shared by the evaluation tests."""
    run_dir = tmp_path_factory.mktemp("eval_smoke") / "run"
    run_script("train.py", "experiment=smoke", f"hydra.run.dir={run_dir}",
               "logging.progress=false", "logging.tensorboard=false")
    return run_dir


@pytest.fixture(autouse=True)
def _one_thread():
    """Evaluate in one torch thread (as evaluate.py does by default), restored afterwards."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)
