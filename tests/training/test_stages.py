"""Staged runs (``stages``): validation, the split of ``train.n_iter``, the stage plan, and a
staged run read as its last stage by cz150_marl.runs. The end-to-end staged train.py call is in
test_train_e2e.py (test_staged_run_stochastic_then_rarl); that experiment=robust_staged is the
three-call recipe of the shipped budget runs, in test_compose.py
(test_t2_check_stages_are_the_shipped_budget_runs).
"""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from cz150_marl import runs
from cz150_marl.training.config import run_config_from_dict
from cz150_marl.training.stages import stage_passthrough, stage_plan, train_run

TWO = [{"name": "a", "share": 0.5, "overrides": ["experiment=smoke", "train=stochastic"]},
       {"name": "b", "share": 0.5, "overrides": ["experiment=smoke"], "start": "last"}]


def staged(n_iter: int = 10, stages=None):
    return run_config_from_dict({"train": {"n_iter": n_iter},
                                 "stages": TWO if stages is None else stages})


@pytest.mark.parametrize(("stages", "message"), [
    ([{**TWO[0], "name": "a/b"}, TWO[1]], r"stages\[0\]\.name must be a directory name"),
    ([{**TWO[0], "name": ".."}, TWO[1]], r"stages\[0\]\.name"),
    ([TWO[0], {**TWO[1], "name": "a"}], "the names must differ"),
    ([{**TWO[0], "share": 0.6}, TWO[1]], "must add up to 1, got 1.1"),
    ([{**TWO[0], "share": -0.5}, {**TWO[1], "share": 1.5}], r"stages\[0\]\.share must be"),
    ([{**TWO[0], "share": float("nan")}, TWO[1]], r"stages\[0\]\.share"),
    ([TWO[0], {**TWO[1], "overrides": ["train.n_iter=3"]}], "may not set train.n_iter"),
    ([TWO[0], {**TWO[1], "overrides": ["+train.init_from=x"]}], "may not set train.init_from"),
    ([TWO[0], {**TWO[1], "overrides": ["stages.0.share=1"]}], "may not set stages.0.share"),
    ([TWO[0], {**TWO[1], "overrides": [3]}], "must be Hydra override strings"),
    ([TWO[0], {**TWO[1], "start": "first"}], r"stages\[1\]\.start must be one of"),
    ([TWO[0], {**TWO[1], "epochs": 3}], r"unknown key\(s\) in stages\[1\]"),
    ([TWO[0], "experiment=smoke"], r"stages\[1\] must be a mapping"),
])
def test_invalid_stages_name_the_key(stages, message):
    with pytest.raises(ValueError, match=message):
        staged(stages=stages)


def test_too_few_iterations_for_the_stages():
    with pytest.raises(ValueError, match="too few for 2 stages"):
        staged(n_iter=1)
    with pytest.raises(ValueError, match="gives a stage no iteration"):
        staged(n_iter=3, stages=[{**TWO[0], "share": 0.9}, {**TWO[1], "share": 0.1}])


def test_stage_iterations_add_up_to_n_iter():
    three = [{"name": f"s{i}", "share": s, "overrides": []} for i, s in
             enumerate((0.1, 0.7, 0.2))]
    assert staged(500, three).stage_iterations == (50, 350, 100)
    assert staged(100, three).stage_iterations == (10, 70, 20)
    assert staged(7, three).stage_iterations == (1, 5, 1)  # 0.7, 5.6, 7 rounded
    assert sum(staged(333, three).stage_iterations) == 333
    assert run_config_from_dict({}).stage_iterations == ()


def test_passthrough_drops_what_the_staged_run_sets():
    keep, start = stage_passthrough(["experiment=robust_staged", "recipe=rarl", "train=rarl",
                                     "seed=3", "train.n_iter=100",
                                     "train.init_from=runs/x", "stages.0.share=0.2",
                                     "+stages=[]", "logging.progress=false",
                                     "env.wind_speed_range=[0,5]"])
    assert keep == ["seed=3", "logging.progress=false", "env.wind_speed_range=[0,5]"]
    assert start == "runs/x"


def test_plan_chains_each_stage_from_the_one_before(tmp_path: Path):
    plan = stage_plan(staged(4), ["seed=2", "train.init_from=/w/start"], tmp_path)
    assert [(s.name, s.n_iter) for s in plan] == [("a", 2), ("b", 2)]
    assert plan[0].run_dir == tmp_path / "a" and plan[0].init_from == "/w/start"
    assert plan[1].init_from == str(tmp_path / "a" / "checkpoints" / "last.pt")  # start: last
    assert plan[1].overrides == ("experiment=smoke", "seed=2", "train.n_iter=2",
                                 f"train.init_from={plan[1].init_from}")
    best = stage_plan(staged(4, [TWO[0], {**TWO[1], "start": "best"}]), [], tmp_path)
    assert best[0].init_from == "" and best[1].init_from == str(tmp_path / "a")
    with pytest.raises(ValueError, match="no stages"):
        stage_plan(run_config_from_dict({}), [], tmp_path)


def test_train_run_needs_compose_for_a_staged_run(tmp_path: Path):
    with pytest.raises(ValueError, match="pass compose"):
        train_run({"train": {"n_iter": 2}, "stages": TWO}, tmp_path)


def _fake_run(d: Path, mode: str, seconds: float) -> None:
    (d / "policies").mkdir(parents=True)
    (d / "policies" / "aircraft.pt").write_bytes(b"")
    (d / "config.yaml").write_text(yaml.safe_dump({"train": {"mode": mode}}))
    (d / "metrics.csv").write_text(f"iteration,time/aircraft/collect_s\n1,{seconds}\n")


def test_runs_read_a_staged_run_as_its_last_stage(tmp_path: Path):
    (tmp_path / "config.yaml").write_text(yaml.safe_dump({"train": {"n_iter": 2},
                                                          "stages": TWO}))
    assert runs.stage_names(tmp_path) == ["a", "b"]
    _fake_run(tmp_path / "a", "stochastic", 1.5)
    with pytest.raises(runs.RunError, match=r"last stage \(b\) has not started"):
        runs.load_run_config(tmp_path)
    _fake_run(tmp_path / "b", "rarl", 2.0)
    assert runs.delivering_dir(tmp_path) == tmp_path / "b"
    assert runs.load_run_config(tmp_path).train.mode == "rarl"
    assert runs.resolve_checkpoint(tmp_path) == tmp_path / "b" / "policies" / "aircraft.pt"
    assert runs.train_seconds(tmp_path) == pytest.approx(3.5)
    assert runs.iterations_before(tmp_path) == 1 and runs.iterations_before(tmp_path / "b") == 0
    assert runs.stage_names(tmp_path / "b") == [] and runs.delivering_dir(tmp_path / "b") == \
        tmp_path / "b"


def _curve_run(d: Path, mode: str, n_iter: int, mpe: list[float]) -> None:
    (d / "policies").mkdir(parents=True)
    (d / "config.yaml").write_text(yaml.safe_dump(
        {"train": {"mode": mode, "n_iter": n_iter, "n_envs": 2},
         "ppo": {"n_steps": 8, "minibatch_size": 16}}))
    cols = "iteration,eval/mpe,eval/maxpe,eval/failure_rate,eval/full_mpe"
    rows = [f"{i + 1},{m},{2 * m},0.0,{m}" for i, m in enumerate(mpe)]
    (d / "metrics.csv").write_text("\n".join([cols, *rows]) + "\n")


def test_a_staged_run_is_one_run_to_discover_and_one_curve(tmp_path: Path):
    from cz150_marl.evaluation.curves import load_curve
    from cz150_marl.evaluation.policies import discover_runs

    run = tmp_path / "sweep" / "0"
    run.mkdir(parents=True)
    (run / "config.yaml").write_text(yaml.safe_dump({"train": {"n_iter": 5}, "stages": TWO}))
    _curve_run(run / "a", "stochastic", 2, [9.0, 7.0])
    _curve_run(run / "b", "rarl", 3, [5.0, 4.0, 3.0])
    assert discover_runs([tmp_path / "sweep"]) == [run.resolve()]  # not its two stages
    curve = load_curve(run)
    assert curve.label.endswith("(staged)") and curve.run_dir == run
    # stage b's samples come after stage a's 2 iterations x 2 envs x 8 steps
    assert curve.samples.tolist() == [16, 32, 48, 64, 80]
    assert curve.values["eval/mpe"].tolist() == [9.0, 7.0, 5.0, 4.0, 3.0]
