"""conf/evaluate.yaml composed by Hydra gives exactly the EvalConfig defaults."""

from __future__ import annotations

import dataclasses

from cz150_marl.evaluation.config import EvalConfig, ExampleConfig, eval_config_from_dict


def _changed(a, b, prefix: str = "") -> set[str]:
    out = set()
    for f in dataclasses.fields(a):
        va, vb = getattr(a, f.name), getattr(b, f.name)
        if dataclasses.is_dataclass(va):
            out |= _changed(va, vb, f"{prefix}{f.name}.")
        elif va != vb or type(va) is not type(vb):
            out.add(f"{prefix}{f.name}")
    return out


def test_default_composition_is_exactly_the_eval_defaults(compose_conf):
    data = compose_conf("evaluate")
    assert "uncertainty" not in data["env"]  # set per condition
    cfg = eval_config_from_dict(data)
    assert _changed(cfg, EvalConfig()) == set()
    assert cfg == EvalConfig()


def test_overrides_change_only_their_keys(compose_conf):
    data = compose_conf("evaluate", "runs=[/tmp/x]", "baselines=[zero]", "n_trials=20",
                        "compile=false", "example.pattern=[-0.02,0.0]", "env.dt=0.02")
    cfg = eval_config_from_dict(data)
    assert _changed(cfg, EvalConfig()) == {"runs", "baselines", "n_trials", "compile",
                                           "example.pattern", "env.dt"}
    assert cfg.runs == ("/tmp/x",) and cfg.example == ExampleConfig(pattern=(-0.02, 0.0))
