"""``protection=env``: evaluate trained policies with the evaluation env's envelope protection."""

from __future__ import annotations

import csv

import pytest

from cz150_marl.evaluation.config import eval_config_from_dict
from cz150_marl.evaluation.pipeline import evaluate


def _rows(smoke_run, out, **changes):
    cfg = {"runs": [str(smoke_run)], "baselines": [], "n_trials": 4, "batch_size": 4,
           "compile": False, "progress": False, "figures": False, "conditions": ["stochastic"],
           "example": {"enabled": False},
           "env": {"alpha_limiter": True, "alpha_limit_deg": 2.0}}  # low: it acts at once
    cfg.update(changes)
    record = evaluate(eval_config_from_dict(cfg), out)
    with open(out / "trials.csv", newline="") as fh:
        return record, list(csv.DictReader(fh))


def test_protection_from_the_env_is_flown_and_labelled(smoke_run, tmp_path) -> None:
    _, own = _rows(smoke_run, tmp_path / "trained")  # the smoke run trained without it
    record, prot = _rows(smoke_run, tmp_path / "env", protection="env")
    assert not own[0]["controller"].endswith("+ protection")
    assert all(r["controller"].endswith("+ protection") for r in prot)
    assert all(r["method"].endswith("+ protection") for r in prot)
    assert record["config"]["protection"] == "env"
    # the same trials (common random numbers), flown with other elevator commands
    assert [r["trial_seed"] for r in own] == [r["trial_seed"] for r in prot]
    assert [r["effort"] for r in own] != [r["effort"] for r in prot]


def test_protection_value_is_checked() -> None:
    with pytest.raises(ValueError, match="protection must be"):
        eval_config_from_dict({"baselines": ["zero"], "protection": "always"})


@pytest.mark.parametrize(("option", "env", "tag"), [
    ("integrator", {"path_integrator": True, "path_integral_gain": 2.0}, "+ integrator"),
    ("auto_trim", {"auto_trim": True, "auto_trim_tau": 0.5}, "+ trim"),
    ("anticipation", {"turn_lead": 99.0}, "+ turn anticipation"),  # within 1 m of a tight turn
    ("anticipation", {"turn_lead": 49.0, "turn_blend": 100.0}, "+ turn anticipation"),
])
def test_layer_from_the_env_is_flown_and_labelled(smoke_run, tmp_path, option, env,
                                                  tag) -> None:
    """``integrator=env`` / ``auto_trim=env`` / ``anticipation=env``: the evaluation env's
    path-error integrator, integrating trim or turn lead for every trained policy (the smoke
    run trained without any), labelled; the same trials, other commands."""
    _, own = _rows(smoke_run, tmp_path / "trained", env=env)
    record, rows = _rows(smoke_run, tmp_path / "env", env=env, **{option: "env"})
    assert not own[0]["controller"].endswith(tag)
    assert all(r["controller"].endswith(tag) for r in rows)
    assert record["config"][option] == "env"
    assert [r["trial_seed"] for r in own] == [r["trial_seed"] for r in rows]
    assert [r["effort"] for r in own] != [r["effort"] for r in rows]


@pytest.mark.parametrize("option", ["integrator", "auto_trim", "anticipation"])
def test_layer_value_is_checked(option) -> None:
    with pytest.raises(ValueError, match=f"{option} must be"):
        eval_config_from_dict({"baselines": ["zero"], option: "on"})
