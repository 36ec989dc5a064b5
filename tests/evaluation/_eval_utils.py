from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def run_script(script: str, *overrides: str, timeout: float = 300
               ) -> subprocess.CompletedProcess:
    """Run a top-level Hydra script (train.py / evaluate.py) in a subprocess."""
    cmd = [sys.executable, str(REPO / script), *overrides]
    # one thread: on a small shared machine, torch's multi-threaded kernels are far slower
    env = dict(os.environ, PYTHONHASHSEED="0", OMP_NUM_THREADS="1")
    proc = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=timeout,
                          env=env)
    if proc.returncode != 0:
        raise AssertionError(f"{script} failed ({proc.returncode}):\n{proc.stdout[-4000:]}\n"
                             f"{proc.stderr[-4000:]}")
    return proc
