"""conf/ composed by Hydra gives exactly the dataclass defaults; presets change only their keys.

The dataclasses are the only copy of every default (cz150_marl.config_store stores them as the
nodes conf/ extends), so these tests replace the old yaml-vs-dataclass equality checks.
"""

from __future__ import annotations

import dataclasses
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from cz150_marl.aircraft import AircraftParams
from cz150_marl.config_store import config_nodes, register_configs
from cz150_marl.envs.config import EnvConfig
from cz150_marl.training.config import PPOConfig, RunConfig, TrainConfig, run_config_from_dict

CONF = Path(__file__).resolve().parents[2] / "conf"


def _same(a, b) -> bool:
    """Equal with equal types, element by element (1 != 1.0 here)."""
    if isinstance(a, (tuple, list)) and isinstance(b, (tuple, list)):
        return type(a) is type(b) and len(a) == len(b) and all(map(_same, a, b))
    return type(a) is type(b) and a == b


def changed(a, b, prefix: str = "") -> set[str]:
    """Dotted names of the fields that differ between two (nested) dataclass instances."""
    out = set()
    for f in dataclasses.fields(a):
        va, vb = getattr(a, f.name), getattr(b, f.name)
        if dataclasses.is_dataclass(va):
            out |= changed(va, vb, f"{prefix}{f.name}.")
        elif not _same(va, vb):
            out.add(f"{prefix}{f.name}")
    return out


def run_config(compose_conf, *overrides: str) -> RunConfig:
    return run_config_from_dict(compose_conf("config", *overrides))


def test_one_run_composition_is_exactly_the_dataclass_defaults(compose_conf):
    """``python train.py recipe=single``: one RARL run of the dataclass defaults."""
    data = compose_conf("config", "recipe=single")
    assert set(data) == {"aircraft", "env", "train", "ppo", "logging", "seed", "resume", "name",
                         "stages"}
    assert data["name"] == "rarl" and data["stages"] == []
    assert "uncertainty" not in data["env"]  # follows train.mode
    cfg = run_config_from_dict(data)
    assert changed(cfg, RunConfig()) == set()
    assert cfg == RunConfig()
    assert cfg.aircraft == AircraftParams() and hash(cfg.aircraft) == hash(AircraftParams())


#: The robust recipe's stages: (name, share, start, overrides).
RECIPE_STAGES = [("stage1", 0.1, "best", ["experiment=robust_start"]),
                 ("stage2", 0.7, "best", ["experiment=robust"]),
                 ("stage3", 0.2, "last", ["experiment=robust_trim", "env.auto_trim_limit=0.8",
                                          "env.auto_trim_tau=2.5", "env.wind_reference=reward"])]


def test_default_is_the_robust_recipe_in_three_stages(compose_conf):
    """``python train.py``: the robust recipe's three stages at T2's 500 iterations
    (conf/recipe/rarl.yaml), otherwise the dataclass defaults; experiment=robust_staged is the
    same config."""
    cfg = run_config(compose_conf)
    assert changed(cfg, RunConfig()) == {"train.n_iter", "stages"}
    assert cfg.train.mode == "rarl" and cfg.train.n_iter == 500
    assert [(s.name, s.share, s.start, list(s.overrides)) for s in cfg.stages] == RECIPE_STAGES
    assert cfg.stage_iterations == (50, 350, 100)
    assert run_config(compose_conf, "experiment=robust_staged") == cfg
    assert run_config(compose_conf, "train=rarl") == cfg
    assert run_config(compose_conf, "train.n_iter=1000").stage_iterations == (100, 700, 200)


@pytest.mark.parametrize("extra", [[], ["train=rarl"], ["experiment=robust_staged"],
                                   ["recipe=rarl"]])
def test_default_stages_compose_their_own_modes(compose_conf, extra):
    """Each stage of ``python train.py seed=3`` composes its experiment's mode and recipe, also
    when the command line names train=rarl, robust_staged or the recipe (not handed on)."""
    from cz150_marl.training.stages import stage_plan

    line = [*extra, "seed=3", "train.device=cpu"]
    plan = stage_plan(run_config(compose_conf, *line), line, Path("/tmp/d"))
    cfgs = [run_config(compose_conf, *stage.overrides) for stage in plan]
    assert [(c.train.mode, c.train.n_iter, c.seed, c.stages) for c in cfgs] == [
        ("stochastic", 50, 3, ()), ("rarl", 350, 3, ()), ("rarl", 100, 3, ())]
    assert [stage.overrides[:1] for stage in plan] == [
        ("experiment=robust_start",), ("experiment=robust",), ("experiment=robust_trim",)]


@pytest.mark.parametrize("overrides", [
    ["train=stochastic"], ["train=adversary_vs_uic"],
    ["train=adversary_vs_policy", "train.opponents=[runs/a]"],
    ["train=aircraft_vs_adversaries", "train.opponents=[runs/a]"],
    ["recipe=single"], *([f"experiment={e}"] for e in (
        "paper", "fast", "smoke", "quick", "robust_start", "robust", "robust_trim")),
    # a preset stays one run when the command line picks RARL for it (as documented runs do)
    ["experiment=quick", "train=rarl"], ["experiment=robust_start", "train=rarl"]])
def test_other_modes_and_presets_train_one_run(compose_conf, overrides):
    cfg = run_config(compose_conf, *overrides)
    assert cfg.stages == ()


def test_stage_3_records_its_flight_computer(compose_conf):
    """The robust recipe's stage 3 records the flight computer its policies are flown with
    (read by evaluate.py and the export only); a name that is none fails naming the key."""
    assert run_config(compose_conf, "experiment=robust_trim").train.flight_computer == \
        "recommended"
    assert run_config(compose_conf, "experiment=robust").train.flight_computer == ""
    with pytest.raises(ValueError, match="train.flight_computer"):
        run_config(compose_conf, "experiment=robust_trim", "train.flight_computer=recomended")


def test_stage_3_delivers_the_mirror_averaged_policy(compose_conf):
    """The robust recipe's stage 3 (so the default of train.py) delivers its aircraft policy
    mirror-averaged; stages 1 and 2 and recipe=single do not."""
    assert run_config(compose_conf, "experiment=robust_trim").train.mirror_policy is True
    assert run_config(compose_conf, "experiment=robust").train.mirror_policy is False
    assert run_config(compose_conf, "recipe=single").train.mirror_policy is False


def test_a_misspelt_recipe_fails(compose_conf):
    with pytest.raises(Exception, match="recipe"):
        compose_conf("config", "recipe=singel")


def test_composed_groups_equal_the_stored_nodes(compose_conf):
    data = compose_conf("config", "recipe=single")
    for group, _, node in config_nodes():
        if group in data:
            assert data[group] == node, group
    top = {name: node for group, name, node in config_nodes() if group is None}
    assert {k: data[k] for k in top["base_config"]} == top["base_config"]


#: What experiment=quick changes (the robust presets build on it).
QUICK_KEYS = {"train.mode", "env.uncertainty", "train.n_iter", "train.n_envs",
              "train.eval_trials", "train.select_best", "train.population",
              "train.population_policy", "ppo.n_steps", "ppo.minibatch_size", "ppo.lr",
              "env.integral_channels", "env.integral_scale", "env.obs_squash",
              "env.reward.termination_penalty"}


@pytest.mark.parametrize(("overrides", "keys"), [
    (["ppo=paper"], {"ppo.gamma"}),
    (["train=stochastic"], {"train.mode", "env.uncertainty"}),
    (["train=adversary_vs_uic"], {"train.mode"}),
    (["train=rarl", "ppo=default", "env=default", "aircraft=cz150", "logging=default"], set()),
    (["experiment=paper"], {"ppo.gamma", "env.observation", "env.tracking_scale"}),
    (["experiment=fast"], {"train.n_envs", "ppo.n_steps", "ppo.minibatch_size", "ppo.lr"}),
    (["experiment=quick"], QUICK_KEYS),
    (["experiment=robust_start"], QUICK_KEYS - {"train.population"}
     | {"env.action_half_range", "env.stochastic_dwell"}),
    (["experiment=robust"], QUICK_KEYS - {"train.mode", "env.uncertainty", "train.select_best",
                                          "train.population", "ppo.lr"}
     | {"env.action_half_range", "env.stochastic_dwell", "env.dwell_time",
        "train.adversary_share", "env.reward.k1_airspeed", "env.reward.k_path"}),
    (["experiment=robust_trim"], QUICK_KEYS - {"train.mode", "env.uncertainty",
                                               "train.select_best", "train.population",
                                               "ppo.lr"}
     | {"env.action_half_range", "env.stochastic_dwell", "env.dwell_time",
        "train.adversary_share", "env.reward.k1_airspeed", "env.reward.k_path",
        "env.auto_trim", "env.auto_trim_channels", "env.auto_trim_limit", "env.bank_limiter",
        "train.flight_computer", "train.mirror_policy"}),
    (["experiment=smoke"], {"train.n_iter", "train.n_envs", "train.compile_env",
                            "train.compile_update", "train.compile_policy", "train.eval_trials",
                            "ppo.n_steps", "ppo.n_epochs"}),
])
@pytest.mark.slow
def test_presets_change_only_their_keys(compose_conf, overrides, keys):
    assert changed(run_config(compose_conf, *overrides, "recipe=single"), RunConfig()) == keys


def test_ppo_paper_is_table_iii(compose_conf):
    p = run_config(compose_conf, "ppo=paper").ppo
    assert p == PPOConfig(gamma=0.99)
    assert (p.lr, p.n_steps, p.minibatch_size, p.n_epochs, p.gamma, p.gae_lambda,
            p.clip_epsilon, p.ent_coef, p.vf_coef, p.max_grad_norm) == (
        3e-4, 2048, 64, 10, 0.99, 0.95, 0.2, 0.0, 0.5, 0.5)


def test_experiment_paper_values(compose_conf):
    cfg = run_config(compose_conf, "experiment=paper")
    assert cfg.env.observation == "paper" and cfg.ppo.gamma == 0.99
    scale = list(EnvConfig().tracking_scale)
    scale[7:10] = [50.0, 50.0, 50.0]
    assert cfg.env.tracking_scale == tuple(scale)


@pytest.mark.parametrize(("preset", "run", "differ"), [
    # stage 1: the shipped start of seed 4 differs only in its seed
    ("robust_start", "robust_hr55dw_s4", {"seed"}),
    # stage 2: the shipped best policy's run also named its start and kept the best iterate
    ("robust", "kpath05_hold_corners_airspeed500_s4", {"seed", "train.init_from",
                                                        "train.select_best"}),
    # stage 3: likewise, from stage 2's iterate 500 (and it printed its progress); the preset
    # also records the flight computer its policies are flown with (train.flight_computer)
    # and delivers the mirror-averaged policy (train.mirror_policy; training is unchanged)
    ("robust_trim", "trimbank_he47_s4", {"seed", "train.init_from", "train.select_best",
                                         "logging.progress", "train.flight_computer",
                                         "train.mirror_policy"}),
])
@pytest.mark.slow
def test_robust_presets_are_the_shipped_recipe(compose_conf, preset, run, differ):
    """experiment=robust_start / robust / robust_trim compose to the configs the shipped runs
    were trained with (results/runs), so the README's commands reproduce them."""
    shipped = yaml.safe_load((CONF.parent / "results" / "runs" / run / "config.yaml").read_text())
    cfg = run_config(compose_conf, f"experiment={preset}", "logging.progress=false")
    assert changed(cfg, run_config_from_dict(shipped)) == differ


def test_robust_preset_is_rarl_at_500_from_a_start(compose_conf):
    cfg = run_config(compose_conf, "experiment=robust", "train.init_from=outputs/start")
    assert (cfg.train.mode, cfg.train.n_iter, cfg.train.adversary_share) == ("rarl", 500, 0.5)
    assert cfg.train.init_from == "outputs/start" and not cfg.train.select_best
    assert (cfg.env.reward.k_path, cfg.env.stochastic_dwell, cfg.env.dwell_time) == (
        0.05, 1.0, 60.0)


def _t2_check():
    import importlib.util

    path = CONF.parent / "benchmarks" / "t2_check.py"
    spec = importlib.util.spec_from_file_location("t2_check", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


#: The shipped budget runs by split: stages -> (run-name prefixes of stages 1-3, seeds).
BUDGET_SPLITS = {(150, 250, 100): (("budget_start", "budget_rarl", "budget500"), range(6)),
                 (100, 300, 100): (("s100_start", "s100_rarl", "s100"), range(4)),
                 (50, 350, 100): (("s50_start", "s50_rarl", "s50"), range(14))}
BUDGET_RUNS = [(stages, prefixes, seed) for stages, (prefixes, seeds) in BUDGET_SPLITS.items()
               for seed in seeds]


@pytest.mark.parametrize(("stages", "prefixes", "seed"), BUDGET_RUNS)
def test_t2_check_stages_are_the_shipped_budget_runs(compose_conf, stages, prefixes, seed):
    """benchmarks/t2_check.py's staged run (``python train.py``'s default recipe at 500 iterations,
    T2's budget, split as given) composes, stage for stage, the configs of the shipped budget runs
    trained by three separate train.py calls (results/runs/budget_start_s<S>, budget_rarl_s<S>,
    budget500_s<S> for 150 + 250 + 100; s100_start_s<S>, s100_rarl_s<S>, s100_s<S> for 100 + 300 +
    100; s50_start_s<S>, s50_rarl_s<S>, s50_s<S> for 50 + 350 + 100), which differ only in where
    their start was stored (stage 3's: stage 2's last.pt, which holds the same weights as the
    iter_NNNN.pt the shipped runs name: the trainer writes both from one state)."""
    from cz150_marl.training.stages import stage_plan

    t2 = _t2_check()
    line = t2.train_overrides(seed, stages)
    plan = stage_plan(run_config(compose_conf, *line), line, Path("/tmp/t2"))
    names = tuple(f"{prefix}_s{seed}" for prefix in prefixes)
    modes = []
    for stage, name in zip(plan, names, strict=True):
        shipped = yaml.safe_load((CONF.parent / "results" / "runs" / name / "config.yaml")
                                 .read_text())
        cfg = run_config(compose_conf, *stage.overrides)
        differ = changed(cfg, run_config_from_dict(shipped))
        # stage 3 now records the flight computer it is flown with and delivers the
        # mirror-averaged policy (neither is read in training)
        assert differ <= {"train.init_from", "train.flight_computer", "train.mirror_policy"}, \
            (name, differ)
        modes.append((cfg.train.mode, cfg.train.n_iter))
    assert modes == [("stochastic", stages[0]), ("rarl", stages[1]), ("rarl", stages[2])]
    assert sum(n for _, n in modes) == t2.BUDGET
    assert plan[1].init_from == "/tmp/t2/stage1"
    assert plan[2].init_from == "/tmp/t2/stage2/checkpoints/last.pt"


def test_t2_check_reports_the_seed_a_run_trained_with(tmp_path):
    """With --skip-train the report names the stage-3 run's own seed (its config.yaml), not
    the --seed flag's default, for an old three-call run's stage 3 and for a staged run."""
    t2 = _t2_check()
    shipped = CONF.parent / "results" / "runs" / "s50_s3"
    assert t2.trained_seed(shipped) == 3
    assert t2.trained_seed(tmp_path) is None  # no config.yaml
    staged = CONF.parent / "results" / "runs" / "t2_s15"  # one train.py call, three stages
    assert t2.trained_seed(staged) == 15
    assert t2.delivered(staged) == staged


def test_train_modes_share_the_train_base(compose_conf):
    for mode in ("rarl", "stochastic", "adversary_vs_uic"):
        cfg = run_config(compose_conf, f"train={mode}", "recipe=single")
        assert cfg.train == TrainConfig(mode=mode)
    for mode in ("adversary_vs_policy", "aircraft_vs_adversaries"):  # they need opponents
        cfg = run_config(compose_conf, f"train={mode}", "train.opponents=[runs/a]")
        assert cfg.train == TrainConfig(mode=mode, opponents=("runs/a",))


def test_yaml_files_hold_no_copy_of_the_defaults():
    """The group defaults extend ``base`` and set nothing; the train modes set only mode."""
    for path in ("aircraft/cz150.yaml", "env/default.yaml", "ppo/default.yaml",
                 "logging/default.yaml"):
        assert yaml.safe_load((CONF / path).read_text()) == {"defaults": ["base", "_self_"]}, path
    for mode in ("rarl", "stochastic", "adversary_vs_uic", "adversary_vs_policy",
                 "aircraft_vs_adversaries"):
        data = yaml.safe_load((CONF / "train" / f"{mode}.yaml").read_text())
        assert data == {"defaults": ["base", "_self_"], "mode": mode}
    paper = yaml.safe_load((CONF / "ppo" / "paper.yaml").read_text())
    assert paper == {"defaults": ["base", "_self_"], "gamma": 0.99}


def test_register_configs_is_idempotent(compose_conf):
    register_configs()
    register_configs()
    assert run_config(compose_conf, "recipe=single") == RunConfig()


@pytest.mark.slow
def test_import_cz150_marl_does_not_import_hydra():
    code = ("import sys, cz150_marl, cz150_marl.training.config, cz150_marl.evaluation.config, "
            "cz150_marl.config_store; print('hydra' in sys.modules or 'omegaconf' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
