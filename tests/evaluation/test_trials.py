from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest
import torch

from cz150_marl.envs.config import EnvConfig
from cz150_marl.evaluation.adversary import resolve_adversary
from cz150_marl.evaluation.config import AdversaryConfig, eval_config_from_dict
from cz150_marl.evaluation.policies import (
    ZeroPolicy,
    baseline_controller,
    controller_from_run,
    discover_runs,
    load_group_policy,
)
from cz150_marl.evaluation.trials import (
    exogenous,
    make_core,
    record_episode,
    run_trials,
    trial_seeds,
)

EXO = ("trial", "seed", "pattern", "kappa", "gamma", "wind_n", "wind_e", "wind_d", "delay",
       "nominal_steps")


class ConstantPolicy:
    def __init__(self, value):
        self.value = torch.tensor(value, dtype=torch.float32)

    def __call__(self, obs):
        return self.value.expand(obs.shape[0], 4)


@pytest.mark.slow
def test_common_random_numbers_two_controllers():
    core = make_core(EnvConfig(), "stochastic")
    seeds = trial_seeds(6, 500)
    a = run_trials(core, ZeroPolicy(), seeds, batch_size=6)
    b = run_trials(core, ConstantPolicy([0.5, -0.4, 0.3, 0.5]), seeds, batch_size=4)
    for k in EXO:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)
    assert len(set(a["pattern"].tolist())) > 1  # patterns vary between trials
    assert not np.allclose(a["effort"], b["effort"])  # ... and the controllers differ


def test_turbulence_noise_and_stochastic_delta_c_are_common():
    core = make_core(EnvConfig(), "stochastic")
    seeds = torch.arange(4) + 77
    s1 = core.initial_state(seeds, torch.zeros_like(seeds))
    s2 = {k: v.clone() for k, v in s1.items()}
    for _ in range(15):
        s1, o1 = core.step(s1, torch.zeros(4, 4))
        s2, o2 = core.step(s2, torch.full((4, 4), 0.7))
        torch.testing.assert_close(s1["turb"], s2["turb"], rtol=0, atol=0)
        torch.testing.assert_close(s1["delta_c"], s2["delta_c"], rtol=0, atol=0)
        torch.testing.assert_close(s1["wind"], s2["wind"], rtol=0, atol=0)
    assert not torch.allclose(s1["x"], s2["x"])


@pytest.mark.slow
def test_trial_results_do_not_depend_on_slots():
    core = make_core(EnvConfig(), "stochastic")
    seeds = trial_seeds(7, 123)
    pol = ConstantPolicy([0.2, 0.1, 0.0, 0.1])
    full = run_trials(core, pol, seeds, batch_size=7)
    slots = run_trials(core, pol, seeds, batch_size=2)
    np.testing.assert_array_equal(full["steps"], slots["steps"])
    np.testing.assert_array_equal(full["failed"], slots["failed"])
    for k in ("mpe", "maxpe", "effort", "sat_any"):
        np.testing.assert_allclose(full[k], slots[k], rtol=1e-4, atol=1e-5, err_msg=k)
    # trial k really is seed base + k, episode 0
    st = core.initial_state(seeds, torch.zeros_like(seeds))
    np.testing.assert_array_equal(exogenous(core, st)["pattern"], full["pattern"])


def test_trials_record_the_mean_delta_c_they_flew_in() -> None:
    from cz150_marl.aircraft import UncertaintyBounds
    from cz150_marl.evaluation.metrics import COEFFICIENTS

    box = UncertaintyBounds()
    seeds = trial_seeds(3, 900)
    res = run_trials(make_core(EnvConfig(), "stochastic"), ZeroPolicy(), seeds, batch_size=3)
    dc = np.stack([res[f"dc_{c}"] for c in COEFFICIENTS], axis=-1)
    assert dc.shape == (3, 6) and np.isfinite(dc).all()
    assert (dc >= np.array(box.delta_min)).all() and (dc <= np.array(box.delta_max)).all()
    assert np.abs(dc).max() > 0 and len({round(v, 9) for v in dc[:, 0]}) == 3  # one per trial


def test_on_step_sees_every_counted_step_of_every_trial() -> None:
    """``run_trials(on_step=...)``: the recorder's live steps per trial and their largest
    path error are the trial's ``steps`` and ``maxpe``, with slots reused (5 trials, 2 slots).
    """
    core = make_core(EnvConfig(), "stochastic")
    seeds = trial_seeds(5, 321)
    steps, worst = np.zeros(5), np.zeros(5)

    def record(new, out, slot_trial, live):
        assert set(new) >= {"x", "s", "pattern"} and out["path_error"].shape == live.shape
        trial = slot_trial[live].numpy()
        steps[trial] += 1
        worst[trial] = np.maximum(worst[trial], out["path_error"][live].double().numpy())

    pol = ConstantPolicy([0.0, 0.8, 0.0, 0.0])  # rolls over within seconds: short trials
    res = run_trials(core, pol, seeds, batch_size=2, on_step=record)
    assert res["failed"].all()
    np.testing.assert_array_equal(steps, res["steps"])
    np.testing.assert_allclose(worst, res["maxpe"], rtol=1e-5)


@pytest.mark.slow
def test_cycle_patterns_and_truncation_lengths():
    from cz150_marl.evaluation.trials import trial_patterns

    core = make_core(EnvConfig.quiet(), "none")
    pats = trial_patterns(core, 3, "cycle")
    res = run_trials(core, ZeroPolicy(), trial_seeds(3, 0), patterns=pats, batch_size=3)
    np.testing.assert_array_equal(res["pattern"], [0, 1, 2])
    assert np.all(res["steps"] <= res["nominal_steps"])
    assert np.all(res["steps"][~res["failed"]] == res["nominal_steps"][~res["failed"]])


def test_load_run_policies_and_checkpoints(smoke_run):
    c = controller_from_run(smoke_run)
    assert (c.method, c.kind, c.n_iter, c.seed) == ("Adversarial", "rl", 2, 0)
    obs = torch.rand(5, 30) * 2 - 1
    final = c.factory(5, None, None, "cpu")(obs)
    for ck in ("last", "iter_0002", "2"):
        other = controller_from_run(smoke_run, ck).factory(5, None, None, "cpu")(obs)
        torch.testing.assert_close(final, other)
    adv, it, path = load_group_policy(smoke_run, "last", "adversary")
    assert adv(torch.zeros(3, 19)).shape == (3, 6) and it == 2
    with pytest.raises(ValueError, match="iter_0099"):
        controller_from_run(smoke_run, "iter_0099")


def test_discover_runs_in_multirun_folder(tmp_path, smoke_run):
    for name in ("train=rarl,seed=0", "train=rarl,seed=1"):
        d = tmp_path / "multirun" / name
        (d / "policies").mkdir(parents=True)
        (d / "config.yaml").write_text((smoke_run / "config.yaml").read_text())
        (d / ".hydra").mkdir()
        (d / ".hydra" / "config.yaml").write_text("x: 1\n")
    (tmp_path / "multirun" / "multirun.yaml").write_text("x: 1\n")
    runs = discover_runs([tmp_path / "multirun"])
    assert [r.name for r in runs] == ["train=rarl,seed=0", "train=rarl,seed=1"]
    assert discover_runs([smoke_run]) == [smoke_run.resolve()]
    with pytest.raises(ValueError, match="no run directory"):
        discover_runs([tmp_path / "multirun" / "train=rarl,seed=0" / ".hydra"])


def test_missing_adversary_names_the_command(tmp_path):
    cfg = AdversaryConfig(search=(str(tmp_path / "nothing"),))
    with pytest.raises(ValueError, match="train=adversary_vs_uic"):
        resolve_adversary(cfg, [])


def test_explicit_non_uic_adversary_is_recorded(smoke_run):
    with pytest.warns(UserWarning, match="not against UIC"):
        info = resolve_adversary(AdversaryConfig(run=str(smoke_run)), [])
    rec = info.record()
    assert rec["train_mode"] == "rarl" and not rec["trained_against_uic"]
    assert rec["source"] == "config" and rec["file"].endswith("adversary.pt")


def test_config_validation():
    with pytest.raises(ValueError, match="unknown evaluation config key"):
        eval_config_from_dict({"n_trails": 3})
    with pytest.raises(ValueError, match="unknown condition"):
        eval_config_from_dict({"conditions": ["windy"]})
    cfg = eval_config_from_dict({"runs": "/some/run", "baselines": ["zero"]})
    assert cfg.runs == ("/some/run",) and cfg.n_trials == 1000


def test_example_episode_records_histories():
    core = make_core(EnvConfig(), "stochastic")
    rec = record_episode(core, ZeroPolicy(), 3, (0.02, 0.21))
    t = rec.action.shape[0]
    assert rec.x.shape == (t + 1, 16) and rec.delta_c.shape == (t + 1, 6)
    assert rec.cmd.shape == (t, 4) and rec.path.shape[1] == 3 and rec.pattern == (0.02, 0.21)
    assert np.all(rec.delta_c <= rec.dc_max + 1e-6) and np.all(rec.delta_c >= rec.dc_min - 1e-6)


@pytest.mark.slow
def test_uic_baseline_if_available():
    pytest.importorskip("cz150_marl.baselines.uic")
    core = make_core(EnvConfig(), "stochastic")
    c = baseline_controller("uic")
    try:
        pol = c.factory(2, core.cfg, core.params, core.device)
    except ValueError as exc:  # the module exists but its controller set is not built (yet)
        if "not found" not in str(exc):
            raise
        pytest.skip(f"UIC controller set not available: {exc}")
    res = run_trials(core, pol, trial_seeds(2, 0), batch_size=2)
    assert np.all(np.isfinite(res["mpe"])) and res["mpe"].shape == (2,)


def _fake_adversary_run(smoke_run, folder):
    import shutil

    d = folder / "train=adversary_vs_uic"
    (d / "policies").mkdir(parents=True)
    text = (smoke_run / "config.yaml").read_text().replace("mode: rarl", "mode: adversary_vs_uic")
    (d / "config.yaml").write_text(text)
    shutil.copy(smoke_run / "policies" / "adversary.pt", d / "policies" / "adversary.pt")
    return d


def test_adversary_found_in_search_folders_and_inputs(tmp_path, smoke_run):
    from cz150_marl.evaluation.pipeline import collect_controllers

    d = _fake_adversary_run(smoke_run, tmp_path / "outputs" / "adversary_vs_uic")
    info = resolve_adversary(AdversaryConfig(search=(str(tmp_path / "outputs"),)), [])
    assert info.source == "found" and info.against_uic and Path(info.run_dir) == d.resolve()
    cfg = eval_config_from_dict({"runs": [str(smoke_run), str(d)], "baselines": ["zero"]})
    controllers, runs, _ = collect_controllers(cfg, torch.device("cpu"))
    assert [c.name for c in controllers] == ["Adversarial-2-s0", "Zero"]
    info = resolve_adversary(cfg.adversary, runs)
    assert info.source == "inputs" and Path(info.run_dir) == d.resolve()


@pytest.mark.slow
def test_example_falls_back_without_adversary(tmp_path):
    from cz150_marl.evaluation.pipeline import evaluate

    cfg = eval_config_from_dict({
        "baselines": ["zero"], "conditions": ["stochastic"], "n_trials": 2, "compile": False,
        "progress": False, "figures": False,
        "adversary": {"search": [str(tmp_path / "none")]}})
    asked, steps = [], []

    def hook(controller, condition, core):  # evaluate(step_hook=...): one recorder per run
        asked.append((controller, condition))
        return lambda new, out, slot_trial, live: steps.append(int(live.sum()))

    rec = evaluate(cfg, tmp_path / "out", step_hook=hook)
    assert rec["adversary"] is None and rec["example"]["condition"] == "stochastic"
    assert any("example episode flown under stochastic" in w for w in rec["warnings"])
    assert (tmp_path / "out" / "tables" / "per_policy.csv").is_file()
    assert asked == [("Zero", "stochastic")]
    with open(tmp_path / "out" / "trials.csv", newline="") as f:
        flown = sum(int(r["steps"]) for r in csv.DictReader(f))
    assert sum(steps) == flown


def test_unclipped_policy_reaches_limits_and_effort_counts_applied_command():
    """A policy with ``clip_action = False`` (the UIC) is limited by the command limits only: its
    aileron command goes past the half range to the limit, and the effort counts what was
    applied."""
    core = make_core(EnvConfig(), "none")
    seeds = trial_seeds(3, 40)
    clipped = run_trials(core, ConstantPolicy([0.0, 3.0, 0.0, 0.0]), seeds, batch_size=3)
    free = ConstantPolicy([0.0, 3.0, 0.0, 0.0])
    free.clip_action = False
    res = run_trials(core, free, seeds, batch_size=3)
    np.testing.assert_allclose(clipped["effort_per_step"], 1.0)  # ||clip(a)|| = 1 each step
    half, hi = float(core.action_half[1]), float(core.cmd_max[1])
    assert (res["effort_per_step"] > 1.0).all()
    assert (res["effort_per_step"] < (hi + 0.1) / half).all()  # bounded by the limit
    assert (res["sat_dA"] == 1.0).all() and (clipped["sat_dA"] == 0.0).all()
    rec = record_episode(core, free, int(seeds[0]), int(res["pattern"][0]))
    np.testing.assert_allclose(rec.cmd[:, 1], hi)
    np.testing.assert_allclose(rec.action[:, 1], (hi - rec.cmd_ref[:, 1]) / half, atol=1e-6)


def test_a_run_meant_for_a_flight_computer_warns_when_flown_without_it(tmp_path, smoke_run,
                                                                         compose_conf):
    """A run recording train.flight_computer (the robust recipe's stage 3: recommended) gets
    a warning when flown without those settings, and none with flight_computer=<it>."""
    import shutil

    from cz150_marl.evaluation.pipeline import collect_controllers

    run = tmp_path / "meant"
    shutil.copytree(smoke_run, run)
    text = (run / "config.yaml").read_text()
    assert "flight_computer: ''" in text
    (run / "config.yaml").write_text(text.replace("flight_computer: ''",
                                                  "flight_computer: recommended"))
    bare = eval_config_from_dict({"runs": [str(run)], "baselines": []})
    _, _, notes = collect_controllers(bare, torch.device("cpu"))
    assert any("flight_computer=recommended" in n and "flown without it" in n for n in notes)
    flown = eval_config_from_dict(compose_conf("evaluate", f"runs=[{run}]", "baselines=[]",
                                               "flight_computer=recommended"))
    _, _, notes = collect_controllers(flown, torch.device("cpu"))
    assert not any("flown without it" in n for n in notes)
    _, _, notes = collect_controllers(eval_config_from_dict({"runs": [str(smoke_run)],
                                                             "baselines": []}),
                                      torch.device("cpu"))
    assert not any("flown without it" in n for n in notes)  # the smoke run records none


def test_mirror_flies_a_runs_policy_mirror_averaged_once(tmp_path, smoke_run):
    """evaluate.py mirror=true: a plain run's policy is wrapped (labelled "+ mirror", the
    mean of its action and the mirror of its mirrored answer); a run whose policy file is
    mirror-averaged already (train.mirror_policy) is labelled so and flown as it is, not
    mirrored twice."""
    import shutil

    from cz150_marl.aircraft import AircraftParams
    from cz150_marl.evaluation.pipeline import collect_controllers
    from cz150_marl.training.models import MirrorPolicyNet, load_policy, save_policy

    cfg = eval_config_from_dict({"runs": [str(smoke_run)], "baselines": [], "mirror": True})
    (c,), _, _ = collect_controllers(cfg, torch.device("cpu"))
    assert c.name == "Adversarial-2-s0 + mirror" and c.method.endswith("+ mirror")
    pol = c.factory(1, cfg.env, cfg.aircraft, torch.device("cpu"))
    assert isinstance(pol.net, MirrorPolicyNet)
    plain = load_policy(smoke_run / "policies" / "aircraft.pt")
    obs = 1.4 * torch.rand(6, plain.net.obs_dim, dtype=torch.float64) - 0.7
    m = pol.net.mean
    torch.testing.assert_close(
        pol(obs), 0.5 * (plain(obs) + m.act_sign * plain((obs * m.obs_sign + m.obs_offset)
                                                         .clamp(-1, 1))))
    run = tmp_path / "mirrored"
    shutil.copytree(smoke_run, run)
    net = MirrorPolicyNet.for_env(plain.net, cfg.env, AircraftParams())
    save_policy(run / "policies" / "aircraft.pt", net, plain.metadata)
    cfg = eval_config_from_dict({"runs": [str(run)], "baselines": [], "mirror": True})
    (c,), _, _ = collect_controllers(cfg, torch.device("cpu"))
    assert c.name == "Adversarial-2-s0 + mirror" and c.method == "Adversarial + mirror"
    assert c.factory(1, cfg.env, cfg.aircraft, torch.device("cpu")).net.mean.base is not None
    with pytest.raises(ValueError, match="mirror must be true or false"):
        eval_config_from_dict({"runs": [str(run)], "mirror": "yes"})
