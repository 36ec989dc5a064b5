from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def run_train(*overrides: str, timeout: float = 300, check: bool = True
              ) -> subprocess.CompletedProcess:
    """Run train.py in a subprocess with the given Hydra overrides."""
    cmd = [sys.executable, str(REPO / "train.py"), *overrides, "logging.progress=false"]
    env = dict(os.environ, PYTHONHASHSEED="0")
    proc = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=timeout, env=env)
    if check and proc.returncode != 0:
        raise AssertionError(f"train.py failed ({proc.returncode}):\n{proc.stdout}\n{proc.stderr}")
    return proc


