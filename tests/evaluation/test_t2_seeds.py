"""benchmarks/t2_seeds.py: the per-seed T2 table over evaluation directories."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


def _module():
    spec = importlib.util.spec_from_file_location("t2_seeds", REPO / "benchmarks" / "t2_seeds.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _write(tmp: Path, name: str, seed: int, adv: tuple, stoch_mpe: float, n_ctrl: int = 1) -> Path:
    d = tmp / name
    d.mkdir()
    mpe, maxpe, fail = adv
    record = {"controllers": [{"seed": seed}] * n_ctrl, "n_trials": 1000, "base_seed": 1000000,
              "summary": [{"condition": "stochastic", "mpe_mean": stoch_mpe, "maxpe_mean": 5.0,
                           "failure_rate": 0.0},
                          {"condition": "adversarial", "mpe_mean": mpe, "maxpe_mean": maxpe,
                           "failure_rate": fail}]}
    (d / "evaluation.json").write_text(json.dumps(record))
    return d


def test_rows_misses_and_totals(tmp_path, capsys) -> None:
    mod = _module()
    dirs = [_write(tmp_path, "b", 3, (2.0, 6.9, 0.001), 1.9),   # misses the MaxPE bar
            _write(tmp_path, "a", 1, (2.0, 6.0, 0.004), 1.8),   # passes
            _write(tmp_path, "c", 2, (2.0, 6.0, 0.006), 2.5)]   # failures and stochastic MPE
    rows = sorted((r for d in dirs for r in mod.load(d)), key=lambda r: r["seed"])
    totals = mod.score(rows)
    assert [r["seed"] for r in rows] == [1, 2, 3]
    assert [r["missed"] for r in rows] == [
        [], ["adversarial/failure_rate", "stochastic/mpe_mean"], ["adversarial/maxpe_mean"]]
    assert totals["all_four"] == 1 and totals["per_bar"]["adversarial/maxpe_mean"] == 2
    assert totals["mean"]["adversarial/maxpe_mean"] == pytest.approx(6.3)
    assert mod.main([str(d) for d in dirs] + ["--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["seeds"] == 3 and out["all_four"] == 1
    with pytest.raises(SystemExit):  # the same seed twice
        mod.main([str(dirs[0]), str(dirs[0])])


def test_several_policies_in_one_evaluation(tmp_path) -> None:
    """An evaluation of several policies is read per seed from its per_policy.csv."""
    mod = _module()
    d = _write(tmp_path, "multi", 0, (2.0, 6.0, 0.0), 1.8, n_ctrl=2)
    (d / "tables").mkdir()
    lines = ["method,n_iter,seed,controller,condition,trials,mpe,maxpe,effort,failure_rate"]
    for seed, maxpe in ((5, 6.1), (6, 6.7)):
        lines += [f"m,100,{seed},c{seed},stochastic,1000,1.9,5.0,800,0.0",
                  f"m,100,{seed},c{seed},adversarial,1000,2.2,{maxpe},800,0.002"]
    (d / "tables" / "per_policy.csv").write_text("\n".join(lines) + "\n")
    rows = {r["seed"]: r for r in mod.load(d)}
    assert set(rows) == {5, 6} and rows[6]["adversarial/maxpe_mean"] == 6.7
    assert mod.score(list(rows.values()))["all_four"] == 1
    (d / "tables" / "per_policy.csv").write_text("\n".join(lines[:3]) + "\n")
    with pytest.raises(ValueError, match="one policy per seed"):
        mod.load(d)


def test_shipped_seeds() -> None:
    """The default list reads the shipped budget policies mirror-averaged (seeds 0-27 and the
    fresh seeds), --plain the 28 trained nets, each on T2's test trials."""
    mod = _module()
    for dirs, seeds in ((mod.SHIPPED, list(range(28)) + list(mod.FRESH_MIRROR)),
                        (mod.SHIPPED_PLAIN, list(range(28)))):
        rows = [r for d in dirs for r in mod.load(REPO / d)]
        assert sorted(r["seed"] for r in rows) == seeds
        assert {(r["trials"], r["base_seed"]) for r in rows} == {(1000, 1000000)}
    record = json.loads((REPO / mod.SHIPPED[0] / "evaluation.json").read_text())
    assert record["config"]["mirror"] is True


def test_group_means_and_subset_share(tmp_path) -> None:
    """Means over disjoint groups of seeds (the paper's four policies per configuration), the
    bars each group misses, and the share of all seed sets of that size meeting all four."""
    mod = _module()
    dirs = [_write(tmp_path, f"s{s}", s, (2.0, maxpe, 0.002), 1.9)
            for s, maxpe in enumerate((6.0, 6.8, 6.2, 6.0, 7.0))]
    rows = sorted((r for d in dirs for r in mod.load(d)), key=lambda r: r["seed"])
    grouped = mod.groups(rows, 2)  # seeds (0, 1), (2, 3); seed 4 left out
    assert [g["seeds"] for g in grouped] == [[0, 1], [2, 3]]
    assert grouped[0]["mean"]["adversarial/maxpe_mean"] == pytest.approx(6.4)
    assert [g["missed"] for g in grouped] == [[], []]
    # of the 10 pairs, the four with seed 4 (6.5-6.9 m) and (1, 2) (6.5 m) miss the MaxPE bar
    assert mod.subset_share(rows, 2) == pytest.approx(0.5)
    assert mod.groups(rows, 6) == [] and mod.subset_share(rows, 6) != mod.subset_share(rows, 6)
    mod.MAX_SUBSETS = 3  # sampled instead of enumerated: still a share in [0, 1]
    assert 0.0 <= mod.subset_share(rows, 2) <= 1.0
    with pytest.raises(SystemExit):
        mod.main([str(d) for d in dirs] + ["--group", "0"])
