"""Atomic checkpoint files: write to a temporary file in the same folder, then rename.

A run killed at any moment leaves either the previous complete file or the new complete file,
never a truncated one (``os.replace`` is atomic on POSIX and Windows).
"""

from __future__ import annotations

import os
import random
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
import torch

__all__ = ["atomic_save", "load_file", "rng_state", "set_rng_state"]


def atomic_save(obj: Any, path: str | Path) -> None:
    """``torch.save`` obj to path atomically (temp file + fsync + rename)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            torch.save(obj, fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def load_file(path: str | Path, device: str | torch.device = "cpu") -> dict[str, Any]:
    """Load a checkpoint or policy file; ValueError naming the file if it is missing/corrupt."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: no such checkpoint file")
    try:
        blob = torch.load(path, map_location=device, weights_only=False)
    except Exception as exc:  # noqa: BLE001 - any unpickling failure means a corrupt file
        raise ValueError(f"{path}: corrupted or unreadable checkpoint ({type(exc).__name__}: "
                         f"{exc})") from exc
    if not isinstance(blob, dict):
        raise ValueError(f"{path}: not a cz150_marl checkpoint (got {type(blob).__name__})")
    return blob


def rng_state() -> dict[str, Any]:
    """Python, numpy and torch RNG states."""
    return {"python": random.getstate(), "numpy": np.random.get_state(),
            "torch": torch.get_rng_state()}


def set_rng_state(state: dict[str, Any]) -> None:
    random.setstate(state["python"])
    np.random.set_state(state["numpy"])
    torch.set_rng_state(state["torch"])
