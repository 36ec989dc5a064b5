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


def test_named_flight_computer_sets_its_layers_and_values(compose_conf):
    """flight_computer=recommended flies its layers from the evaluation env with the preset's
    values, the same settings the export's --flight-computer recommended writes; command-line
    overrides still win."""
    from cz150_marl.envs.config import FLIGHT_COMPUTER_LAYERS, flight_computer_settings
    from cz150_marl.export import flight_computer_overrides

    cfg = eval_config_from_dict(compose_conf("evaluate", "flight_computer=recommended"))
    want = flight_computer_settings("recommended")
    assert {f: getattr(cfg.env, f) for f in want} == want
    assert flight_computer_overrides(["recommended"]) == want
    assert (cfg.protection, cfg.integrator, cfg.anticipation, cfg.auto_trim) == (
        "env", "env", "env", "trained")
    fields = {f for layer in ("protection", "integrator", "anticipation")
              for f in FLIGHT_COMPUTER_LAYERS[layer]}
    changed = {f"env.{f}" for f in fields if getattr(cfg.env, f) != getattr(EvalConfig().env, f)}
    assert _changed(cfg, EvalConfig()) == {"protection", "integrator", "anticipation"} | changed
    assert want["turn_lead"] == 8.0 and want["turn_blend"] == 16.0
    assert want["bank_limit_deg"] == 65.0
    cfg = eval_config_from_dict(compose_conf("evaluate", "flight_computer=recommended",
                                             "env.turn_lead=10"))
    assert cfg.env.turn_lead == 10 and cfg.env.pitch_limiter
