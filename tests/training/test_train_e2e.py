"""End-to-end tests of train.py: outputs, resume after a kill, sweeps."""

from __future__ import annotations

import csv
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch
import yaml
from _train_utils import REPO, run_train

from cz150_marl.training.checkpoint import load_file
from cz150_marl.training.models import load_policy

pytestmark = pytest.mark.slow  # subprocess runs / compiles: pytest -m 'not slow' skips


def read_metrics(run_dir: Path) -> list[dict[str, str]]:
    with open(run_dir / "metrics.csv", newline="") as fh:
        return list(csv.DictReader(fh))


def test_smoke_rarl_outputs(smoke_run: Path) -> None:
    cfg = yaml.safe_load((smoke_run / "config.yaml").read_text())
    assert cfg["train"]["mode"] == "rarl" and cfg["train"]["n_iter"] == 2
    rows = read_metrics(smoke_run)
    assert [int(r["iteration"]) for r in rows] == [1, 2]
    for key in ("train/aircraft/loss_objective", "train/adversary/loss_critic",
                "train/aircraft/approx_kl", "train/aircraft/clip_fraction",
                "train/aircraft/explained_variance", "rollout/aircraft/path_error_mean",
                "time/aircraft/env_steps_per_s"):
        assert key in rows[0], key
    ckpt = load_file(smoke_run / "checkpoints" / "last.pt")
    assert ckpt["iteration"] == 2 and ckpt["phase"] == 0
    assert set(ckpt["actor"]) == {"aircraft", "adversary"}
    assert set(ckpt["optim"]) == {"aircraft", "adversary"}
    assert {"python", "numpy", "torch"} <= set(ckpt["rng"])
    assert (smoke_run / "checkpoints" / "iter_0002.pt").exists()
    assert any((smoke_run / "tb").iterdir())
    pol = load_policy(smoke_run / "policies" / "aircraft.pt")
    act = pol(torch.zeros(5, 30))  # 27 paper channels + GPS ground velocity
    assert act.shape == (5, 4) and torch.isfinite(act).all()
    assert load_policy(smoke_run / "policies" / "adversary.pt")(torch.zeros(2, 19)).shape == (2, 6)
    # no temporary files left behind by the atomic writes
    assert not list((smoke_run / "checkpoints").glob("*.tmp"))


STAGED = ("stages=[{name:a,share:0.5,overrides:['experiment=smoke','train=stochastic']},"
          "{name:b,share:0.5,overrides:['experiment=smoke'],start:last}]")


def test_staged_run_stochastic_then_rarl(compose_conf, tmp_path: Path) -> None:
    """One train.py call trains a stochastic stage, then a RARL stage from its last iterate;
    the staged run reads as its last stage, and rerunning it trains nothing."""
    import json

    from cz150_marl import runs
    from cz150_marl.training.config import run_config_from_dict
    from cz150_marl.training.stages import train_stages

    line = ["experiment=smoke", STAGED, "train.n_iter=2", "seed=4"]
    proc = run_train(*line, f"hydra.run.dir={tmp_path}")
    assert "initialised aircraft from " + str(tmp_path / "a" / "checkpoints" / "last.pt") in (
        proc.stdout + proc.stderr)
    a, b = tmp_path / "a", tmp_path / "b"
    # stage a: stochastic, no adversary
    assert len(read_metrics(a)) == 1
    assert not any(k.startswith("train/adversary") for k in read_metrics(a)[0])
    assert set(load_file(a / "checkpoints" / "last.pt")["actor"]) == {"aircraft"}
    assert (a / "policies" / "aircraft.pt").exists()
    assert not (a / "policies" / "adversary.pt").exists()
    # stage b: RARL from a, the staged run's delivery
    assert set(load_file(b / "checkpoints" / "last.pt")["actor"]) == {"aircraft", "adversary"}
    assert yaml.safe_load((b / "config.yaml").read_text())["train"]["init_from"] == str(
        a / "checkpoints" / "last.pt")
    record = json.loads((tmp_path / "stages.json").read_text())
    assert record["delivered"] == "b" and [s["n_iter"] for s in record["stages"]] == [1, 1]
    assert runs.load_run_config(tmp_path).train.mode == "rarl"
    assert runs.resolve_checkpoint(tmp_path) == b / "policies" / "aircraft.pt"
    assert load_policy(runs.resolve_checkpoint(tmp_path))(torch.zeros(3, 30)).shape == (3, 4)
    # evaluate.py labels it with the staged run's iterations (1 + 1), not its last stage's
    from cz150_marl.evaluation.policies import controller_from_run

    assert controller_from_run(tmp_path).n_iter == 2 and controller_from_run(b).n_iter == 1
    # the same staged run again: both stages finished, nothing trained
    before = {p: (p / "metrics.csv").read_text() for p in (a, b)}
    cfg = run_config_from_dict(compose_conf("config", *line))
    out = train_stages(cfg, line, tmp_path, lambda o: compose_conf("config", *o))
    assert out["message"].startswith(f"run directory: {tmp_path}")
    assert {p: (p / "metrics.csv").read_text() for p in (a, b)} == before


def test_kill_and_resume(tmp_path: Path) -> None:
    overrides = ["experiment=smoke", "train.n_iter=4", f"hydra.run.dir={tmp_path}",
                 "logging.tensorboard=false", "logging.progress=false"]
    cmd = [sys.executable, str(REPO / "train.py"), *overrides]
    proc = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    last = tmp_path / "checkpoints" / "last.pt"
    deadline = time.time() + 240
    killed_at = None
    try:
        while time.time() < deadline and proc.poll() is None:
            if last.exists():
                try:
                    it = load_file(last)["iteration"]
                except ValueError:
                    it = -1  # never happens with atomic writes; keep polling
                assert it != -1, "checkpoint was unreadable while being written"
                if it >= 1:
                    os.killpg(proc.pid, signal.SIGKILL)
                    killed_at = it
                    break
            time.sleep(0.05)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    assert killed_at is not None and killed_at < 4, "run finished before it could be killed"
    # the same command resumes and completes
    run_train(*overrides)
    rows = read_metrics(tmp_path)
    assert [int(r["iteration"]) for r in rows] == [1, 2, 3, 4]
    assert load_file(last)["iteration"] == 4


def test_resume_finished_run_is_a_no_op(smoke_run: Path, tmp_path: Path) -> None:
    import shutil

    run = tmp_path / "copy"
    shutil.copytree(smoke_run, run)
    before = (run / "metrics.csv").read_text()
    run_train("experiment=smoke", f"hydra.run.dir={run}")
    assert (run / "metrics.csv").read_text() == before


def test_joblib_sweep_two_seeds(tmp_path: Path) -> None:
    run_train("-m", "experiment=smoke", "seed=0,1", "hydra/launcher=local",
              f"hydra.sweep.dir={tmp_path}", "logging.tensorboard=false", timeout=400)
    runs = sorted(p.parent.parent for p in tmp_path.rglob("policies/aircraft.pt"))
    assert len(runs) == 2
    seeds = sorted(yaml.safe_load((r / "config.yaml").read_text())["seed"] for r in runs)
    assert seeds == [0, 1]
    a = [read_metrics(r)[0]["train/aircraft/loss_critic"] for r in runs]
    assert a[0] != a[1]


def test_slurm_launcher_config_with_submitit_local(tmp_path: Path) -> None:
    """conf/hydra/launcher/slurm.yaml's code path (submitit), run by submitit's local executor."""
    run_train("-m", "experiment=smoke", "train.n_iter=1", "seed=3", "hydra/launcher=slurm_local",
              f"hydra.sweep.dir={tmp_path}", "logging.tensorboard=false", timeout=400)
    runs = [p.parent.parent for p in tmp_path.rglob("policies/aircraft.pt")]
    assert len(runs) == 1
    assert yaml.safe_load((runs[0] / "config.yaml").read_text())["seed"] == 3
    assert [int(r["iteration"]) for r in read_metrics(runs[0])] == [1]


@pytest.mark.parametrize("override, key", [
    ("train.n_iter=-1", "train.n_iter"),
    ("ppo.minibatch_size=100000", "ppo.minibatch_size"),
    ("train.mode=bogus", "train.mode"),
    ("ppo.n_steps=0", "ppo.n_steps"),
])
def test_invalid_config_names_the_key(compose_conf, override: str, key: str) -> None:
    """The config train.py composes fails its one conversion with an error naming the key."""
    from cz150_marl.training.config import run_config_from_dict

    with pytest.raises(ValueError, match=key.replace(".", r"\.")):
        run_config_from_dict(compose_conf("config", "experiment=smoke", override))


def test_invalid_config_fails_train_py_naming_the_key(tmp_path: Path) -> None:
    """The same through the CLI: train.py exits non-zero and prints the key."""
    proc = run_train("experiment=smoke", "train.mode=bogus", f"hydra.run.dir={tmp_path}",
                     check=False)
    assert proc.returncode != 0
    assert "train.mode" in proc.stderr + proc.stdout


def test_learning_curve_columns_and_figure(smoke_run: Path, tmp_path: Path) -> None:
    """The smoke run logs its learning-curve point at the end; the curves CLI draws it."""
    from cz150_marl.evaluation import curves

    rows = read_metrics(smoke_run)
    assert {"eval/mpe", "eval/maxpe", "eval/failure_rate", "eval/full_mpe"} <= set(rows[0])
    assert float(rows[-1]["eval/full_mpe"]) > 0.0
    out = tmp_path / "curves.png"
    assert curves.main([str(smoke_run), "--out", str(out)]) == 0
    assert out.stat().st_size > 10_000
    assert curves.main([str(tmp_path / "nothing_here"), "--out", str(out)]) == 2
