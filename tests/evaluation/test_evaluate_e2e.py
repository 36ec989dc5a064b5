from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
from _eval_utils import run_script

from cz150_marl.envs.core import END_CAUSES
from cz150_marl.evaluation.tables import (
    read_csv_table,
    read_markdown_table,
    read_trials,
    stats,
)

pytestmark = pytest.mark.slow  # subprocess runs / compiles: pytest -m 'not slow' skips

N = 5
TABLES = ("per_policy", "per_method", "failure_causes", "rl_vs_uic")
FIGURES = ("distributions_stochastic.png", "distributions_adversarial.png", "rl_vs_uic.png",
           "example_states.png", "example_delta_c.png")


@pytest.fixture(scope="module")
def evaluation(smoke_run, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("evaluate") / "out"
    proc = run_script("evaluate.py", f"runs=[{smoke_run}]", "baselines=[zero]",
                      f"n_trials={N}", "batch_size=3", "compile=false", "progress=false",
                      f"adversary.run={smoke_run}", f"hydra.run.dir={out}")
    assert "Evaluation: 5 trials" in proc.stdout  # the summary
    assert "adversary:" in proc.stdout
    return out


def test_every_output_file_exists(evaluation):
    for t in TABLES:
        for ext in ("csv", "md", "tex"):
            assert (evaluation / "tables" / f"{t}.{ext}").stat().st_size > 0, (t, ext)
    for f in FIGURES:
        data = (evaluation / "figures" / f).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 5000, f
    for f in ("trials.csv", "controllers.csv", "evaluation.json", "example_episode.npz",
              "evaluate.yaml"):
        assert (evaluation / f).is_file(), f
    tex = (evaluation / "tables" / "per_method.tex").read_text()
    assert r"\toprule" in tex and r"\midrule" in tex and r"\bottomrule" in tex


def test_raw_trials_and_common_random_numbers(evaluation):
    rows = read_trials(evaluation / "trials.csv")
    assert len(rows) == 2 * 2 * N  # controllers x conditions x trials
    assert {r["controller"] for r in rows} == {"Adversarial-2-s0", "Zero"}
    for cond in ("stochastic", "adversarial"):
        by = {}
        for r in rows:
            if r["condition"] == cond:
                by.setdefault(r["trial"], []).append(r)
        assert len(by) == N
        for trial_rows in by.values():
            assert len(trial_rows) == 2
            a, b = trial_rows
            for k in ("trial_seed", "pattern", "kappa", "gamma", "wind_n", "wind_e",
                      "delay", "nominal_steps"):
                assert a[k] == b[k], k
    adv_rows = [r for r in rows if r["condition"] == "adversarial"]
    assert all(r["adversary"] for r in adv_rows)
    assert not any(r["adversary"] for r in rows if r["condition"] == "stochastic")


def test_tables_parse_back_to_raw_numbers(evaluation):
    rows = read_trials(evaluation / "trials.csv")

    def sel(ctrl=None, cond=None, group=None):
        return [r for r in rows if (ctrl is None or r["controller"] == ctrl)
                and (cond is None or r["condition"] == cond)
                and (group is None or r["group"] == group)]

    pp = read_csv_table(evaluation / "tables" / "per_policy.csv")
    assert len(pp) == 4
    for t in pp:
        rs = sel(t["controller"], t["condition"])
        assert int(t["trials"]) == len(rs) == N
        for k in ("mpe", "maxpe", "effort"):
            assert float(t[k]) == pytest.approx(np.mean([r[k] for r in rs]), rel=1e-12)
        assert float(t["failure_rate"]) == pytest.approx(np.mean([r["failed"] for r in rs]))
    md = read_markdown_table(evaluation / "tables" / "per_policy.md")
    assert len(md) == 4
    for t, m in zip(pp, md, strict=True):
        assert m["Controller"] == t["controller"] and m["Condition"] == t["condition"]
        assert float(m["MPE (m)"]) == pytest.approx(float(t["mpe"]), abs=5e-4)
        assert float(m["MaxPE (m)"]) == pytest.approx(float(t["maxpe"]), abs=5e-4)
        assert float(m["Control effort"]) == pytest.approx(float(t["effort"]), abs=5e-4)
    tex = (evaluation / "tables" / "per_policy.tex").read_text()
    for t in pp:
        assert f"{float(t['mpe']):.3f}" in tex

    pm = read_csv_table(evaluation / "tables" / "per_method.csv")
    assert {(t["group"], t["condition"]) for t in pm} == {
        (g, c) for g in ("Adversarial, 2", "Zero") for c in ("stochastic", "adversarial")}
    for t in pm:
        rs = sel(cond=t["condition"], group=t["group"])
        for m in ("mpe", "maxpe"):
            s = stats(r[m] for r in rs)
            for k in ("mean", "std", "median", "p95"):
                assert float(t[f"{m}_{k}"]) == pytest.approx(s[k], rel=1e-12), (m, k)
        assert float(t["effort_mean"]) == pytest.approx(np.mean([r["effort"] for r in rs]))
        assert float(t["sat_dE"]) == pytest.approx(np.mean([r["sat_dE"] for r in rs]))
    md = read_markdown_table(evaluation / "tables" / "per_method.md")
    for t, m in zip(pm, md, strict=True):
        assert float(m["MPE p95"]) == pytest.approx(float(t["mpe_p95"]), abs=5e-4)
        assert float(m["Failed (%)"]) == pytest.approx(100 * float(t["failure_rate"]), abs=5e-4)

    rv = read_csv_table(evaluation / "tables" / "rl_vs_uic.csv")
    assert [t["group"] for t in rv] == ["Adversarial, 2", "Zero"]
    for t in rv:
        for cond in ("stochastic", "adversarial"):
            rs = sel(cond=cond, group=t["group"])
            assert float(t[f"{cond}_mpe"]) == pytest.approx(np.mean([r["mpe"] for r in rs]))
    assert "UIC baseline not evaluated" in (evaluation / "tables" / "rl_vs_uic.md").read_text()


def test_trials_say_why_they_ended_and_the_causes_table_counts_them(evaluation):
    rows = read_trials(evaluation / "trials.csv")
    for r in rows:
        assert r["end"] in ("none", *END_CAUSES)
        assert (r["end"] != "none") == bool(r["failed"]), r
    assert any(r["failed"] for r in rows)  # the zero-action controller fails its trials
    fc = read_csv_table(evaluation / "tables" / "failure_causes.csv")
    assert len(fc) == 4
    for t in fc:
        rs = [r for r in rows if r["group"] == t["group"] and r["condition"] == t["condition"]]
        shares = [float(t[f"end_{c}"]) for c in END_CAUSES]
        for c, share in zip(END_CAUSES, shares, strict=True):
            assert share == pytest.approx(np.mean([r["end"] == c for r in rs]))
        assert sum(shares) == pytest.approx(float(t["failure_rate"]))
        failed = [r for r in rs if r["failed"]]
        if failed:
            assert float(t["end_at"]) == pytest.approx(
                np.mean([r["steps"] / r["nominal_steps"] for r in failed]))


def test_record_names_the_adversary(evaluation, smoke_run):
    rec = json.loads((evaluation / "evaluation.json").read_text())
    adv = rec["adversary"]
    assert Path(adv["run_dir"]) == smoke_run.resolve()
    assert adv["train_mode"] == "rarl" and adv["trained_against_uic"] is False
    assert any("not against UIC" in w for w in rec["warnings"])
    assert rec["example"]["pattern"] == [0.02, 0.21]
    assert rec["example"]["controllers"] == ["Adversarial-2-s0"]
    assert re.search(r"evaluation adversary .*train\.mode=rarl",
                     (evaluation / "tables" / "per_policy.md").read_text())
    ex = np.load(evaluation / "example_episode.npz")
    assert ex["Adversarial-2-s0/x"].shape[1] == 16
    assert {t["condition"] for t in rec["timing"]} == {"stochastic", "adversarial"}
