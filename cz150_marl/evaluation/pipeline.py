"""The whole evaluation (``evaluate.py``): controllers x conditions x trials -> raw results,
tables, figures and a summary.

Output directory layout::

    trials.csv                raw results, one row per controller x condition x trial
    controllers.csv           the controllers (method, N_iter, seed, run dir, weights file)
    evaluation.json           config, adversary used, timings, warnings, file list
    tables/{per_policy,per_method,failure_causes,rl_vs_uic}.{csv,md,tex}
    figures/distributions_<condition>.png, rl_vs_uic.png,
            example_states.png, example_delta_c.png
    example_episode.npz       histories of the example episode (per controller)
"""

from __future__ import annotations

import dataclasses
import json
import math
import platform
import time
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch

from cz150_marl.envs.config import (
    FLIGHT_COMPUTER_LAYERS,
    INTERFACE_FIELDS,
    TRAINING_FIELDS,
    EnvConfig,
    flies_flight_computer,
)
from cz150_marl.envs.core import GameCore
from cz150_marl.evaluation.adversary import AdversaryInfo, resolve_adversary
from cz150_marl.evaluation.config import EvalConfig
from cz150_marl.evaluation.metrics import METRIC_COLUMNS
from cz150_marl.evaluation.policies import (
    Controller,
    baseline_controller,
    controller_from_run,
    discover_runs,
    load_run_config,
    unique_names,
)
from cz150_marl.evaluation.tables import (
    failure_causes_table,
    per_method_table,
    per_policy_table,
    rl_vs_uic_table,
    write_trials,
)
from cz150_marl.evaluation.trials import (
    AdversaryView,
    make_core,
    record_episode,
    run_trials,
    trial_patterns,
    trial_seeds,
)
from cz150_marl.training.models import DeterministicPolicy, MirrorPolicyNet

__all__ = ["evaluate", "TRIAL_COLUMNS", "collect_controllers"]

#: Columns of ``trials.csv``.
TRIAL_COLUMNS = ("controller", "method", "group", "kind", "n_iter", "run_seed", "condition",
                 "adversary", "trial", "trial_seed", "pattern", "kappa", "gamma", "wind_n",
                 "wind_e", "wind_d", "wind_speed", "wind_heading_deg", "delay",
                 "nominal_steps", *METRIC_COLUMNS, "end")


def _env_diff(a: Any, b: Any) -> list[str]:
    """World settings where a and b differ: not the aircraft interface (each policy keeps its
    own observation and action map), not the reward (no evaluation metric uses it), not the
    training-time distributions (reset patterns, dwell process).
    """
    da, db = dataclasses.asdict(a), dataclasses.asdict(b)
    skip = {"uncertainty", "reward", *TRAINING_FIELDS, *INTERFACE_FIELDS}
    return sorted(k for k in da if k not in skip and da[k] != db.get(k))


#: The flight-computer layers a trained policy may fly with the evaluation env's settings of
#: instead of its own: (EvalConfig choice, the EnvConfig fields it takes, the tables' tag,
#: whether the evaluation env has the layer on).
_FLIGHT_COMPUTER = tuple(
    (choice, FLIGHT_COMPUTER_LAYERS[choice], layer, on) for choice, layer, on in (
        ("protection", "protection", lambda env: env.protected),
        ("integrator", "integrator", lambda env: env.path_integrator),
        ("auto_trim", "trim", lambda env: env.auto_trim),
        ("anticipation", "turn anticipation", lambda env: env.turn_lead > 0 or env.turn_blend > 0)))


def _observed_env(cfg: EvalConfig, c: Controller) -> EnvConfig:
    """The evaluation env with the aircraft interface controller c was trained with (with
    ``protection=env`` the evaluation env's envelope protection instead of its own, with
    ``integrator=env`` its path-error integrator, with ``auto_trim=env`` its integrating trim,
    with ``anticipation=env`` its turn lead and blend).
    """
    trained = c.info.get("env") if c.kind == "rl" else None
    if trained is None:
        return cfg.env
    env = cfg.env.with_interface_of(trained)
    for choice, fields, _, _ in _FLIGHT_COMPUTER:
        if getattr(cfg, choice) == "env":
            env = env.replace(**{f: getattr(cfg.env, f) for f in fields})
    return env


class _Cores:
    """The cores of one condition: the evaluation env's, plus one per other aircraft interface
    (observation layout, action map) among the controllers (same world and trials, common
    random numbers); the adversary plays in each through an :class:`AdversaryView` of the
    evaluation env.
    """

    def __init__(self, cfg: EvalConfig, condition: str, device: torch.device, compile: bool):
        self.cfg, self.condition, self.device, self.compile = cfg, condition, device, compile
        self.base = make_core(cfg.env, condition, cfg.aircraft, device, compile)
        self._cores = {cfg.env.interface_key(): self.base}

    def for_controller(self, c: Controller) -> GameCore:
        env = _observed_env(self.cfg, c)
        key = env.interface_key()
        if key not in self._cores:
            self._cores[key] = make_core(env, self.condition, self.cfg.aircraft, self.device,
                                         self.compile)
        return self._cores[key]

    def adversary_for(self, core: GameCore, policy: Any) -> Any:
        if policy is None or core is self.base:
            return policy
        return AdversaryView(policy, self.base)


def _mirrored(c: Controller, cfg: EvalConfig, device: torch.device) -> Controller:
    """``mirror=true``: controller c flying its policy mirror-averaged (unchanged if its
    policy file is mirror-averaged already, as ``train.mirror_policy`` delivers it).
    """
    pol = c.factory(1, _observed_env(cfg, c), cfg.aircraft, device)
    if isinstance(pol.net, MirrorPolicyNet):
        return c
    net = MirrorPolicyNet.for_env(pol.net, c.info["env"], cfg.aircraft)
    mirrored = DeterministicPolicy(net).eval()
    return dataclasses.replace(c, name=f"{c.name} + mirror", method=f"{c.method} + mirror",
                               factory=lambda n, env, air, dev, _p=mirrored: _p.to(dev))


def collect_controllers(cfg: EvalConfig, device: torch.device
                        ) -> tuple[list[Controller], list[Path], list[str]]:
    """Controllers from the input runs + baselines; adversary runs among the inputs; warnings."""
    notes: list[str] = []
    runs = discover_runs(cfg.runs) if cfg.runs else []
    controllers: list[Controller] = []
    adversary_runs: list[Path] = []
    for r in runs:
        mode = load_run_config(r).train.mode
        if mode == "adversary_vs_uic":
            adversary_runs.append(r)
            continue
        if mode == "adversary_vs_policy":  # no aircraft; never the evaluation adversary
            notes.append(f"{r}: an adversary_vs_policy run (no aircraft to evaluate; the "
                         "adversarial condition uses an adversary trained against UIC) skipped")
            continue
        c = controller_from_run(r, cfg.checkpoint, device)
        for choice, fields, layer, on in _FLIGHT_COMPUTER:  # label what the evaluation changed
            if getattr(cfg, choice) == "env" and any(
                    getattr(c.info["env"], f) != getattr(cfg.env, f) for f in fields):
                tag = f"+ {layer}" if on(cfg.env) else f"without {layer}"
                c = dataclasses.replace(c, name=f"{c.name} {tag}", method=f"{c.method} {tag}")
        if cfg.mirror:
            c = _mirrored(c, cfg, device)
        meant = c.info.get("flight_computer")
        if meant and not flies_flight_computer(_observed_env(cfg, c), meant):
            notes.append(f"{r}: trained to be flown with flight_computer={meant} (its "
                         f"train.flight_computer) but flown without it here; add "
                         f"flight_computer={meant} to fly it as measured (docs/evaluation.md)")
        diff = _env_diff(c.info["env"], cfg.env)
        if diff:
            notes.append(f"{r}: trained with env settings {diff} differing from the "
                         "evaluation env (it flies the evaluation's world through its own "
                         "interface)")
        controllers.append(c)
    controllers += [baseline_controller(b) for b in cfg.baselines]
    if not controllers:
        raise ValueError("no controllers to evaluate (only adversary runs among the inputs)")
    unique_names(controllers)
    for c in controllers:  # fail before any trial runs if a controller cannot be built
        c.factory(1, _observed_env(cfg, c), cfg.aircraft, device)
    return controllers, runs, notes


def _pick_example(cfg: EvalConfig, controllers: list[Controller], rows: list[dict[str, Any]],
                  condition: str) -> list[Controller]:
    if cfg.example.controllers:
        want = set(cfg.example.controllers)
        chosen = [c for c in controllers if c.name in want or c.group in want]
        if not chosen:
            raise ValueError(f"example.controllers={list(want)} match none of "
                             f"{[c.name for c in controllers]}")
        return chosen
    cond = condition if condition in cfg.conditions else cfg.conditions[0]
    rl = [c for c in controllers if c.kind == "rl"]
    chosen = []
    if rl:
        def mpe(c: Controller) -> float:
            v = [r["mpe"] for r in rows if r["controller"] == c.name and r["condition"] == cond]
            m = float(np.nanmean(v)) if v else math.inf
            return m if math.isfinite(m) else math.inf

        chosen.append(min(rl, key=mpe))
    base = [c for c in controllers if c.kind != "rl"]
    chosen += [c for c in base if c.kind != "zero"] or ([] if rl else base)
    return chosen


def evaluate(cfg: EvalConfig, out_dir: str | Path,
             step_hook: Callable[[str, str, GameCore], Any] | None = None) -> dict[str, Any]:
    """Run the evaluation described by cfg into out_dir; returns the summary record.

    ``step_hook(controller, condition, core)``, when given, is asked before each controller's
    trials under each condition for a per-step recorder, passed to
    :func:`~cz150_marl.evaluation.trials.run_trials` as its ``on_step`` (None: none for
    these trials); ``benchmarks/maxpe_anatomy.py`` uses it.
    """
    out = Path(out_dir)
    (out / "tables").mkdir(parents=True, exist_ok=True)
    if cfg.threads:
        torch.set_num_threads(cfg.threads)
    device = torch.device(cfg.device)
    controllers, runs, notes = collect_controllers(cfg, device)
    adversary: AdversaryInfo | None = None
    example_condition = cfg.example.condition
    if cfg.needs_adversary:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            try:
                adversary = resolve_adversary(cfg.adversary, runs, device)
            except ValueError as exc:
                if "adversarial" in cfg.conditions:
                    raise
                # only the example wanted the adversary: fly it under the first condition
                example_condition = cfg.conditions[0]
                notes.append(f"example episode flown under {example_condition}: {exc}")
        notes += [str(w.message) for w in caught]
    n = cfg.n_trials
    seeds = trial_seeds(n, cfg.base_seed)
    total = len(controllers) * len(cfg.conditions) * n
    bar = None
    if cfg.progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=total, desc="evaluate", unit="trial", dynamic_ncols=True)
    rows: list[dict[str, Any]] = []
    timing: list[dict[str, Any]] = []
    t_start = time.perf_counter()
    try:
        for cond in cfg.conditions:
            t0 = time.perf_counter()
            cores = _Cores(cfg, cond, device, cfg.compile)
            patterns = trial_patterns(cores.base, n, cfg.patterns)
            b = min(cfg.batch_size, n)
            flown = [cores.for_controller(c) for c in controllers]
            policies = [c.factory(b, core.cfg, cfg.aircraft, device)
                        for c, core in zip(controllers, flown, strict=True)]
            for core in {id(k): k for k in flown}.values():
                _warm_up(core, b, {GameCore.clips_action(p)
                                   for p, k in zip(policies, flown, strict=True) if k is core})
            build_s = time.perf_counter() - t0
            adv_policy = adversary.policy if (adversary and cond == "adversarial") else None
            for c, policy, core in zip(controllers, policies, flown, strict=True):
                if bar is not None:
                    bar.set_postfix_str(f"{c.name} | {cond}")
                t1 = time.perf_counter()
                res = run_trials(core, policy, seeds,
                                 adversary=cores.adversary_for(core, adv_policy),
                                 patterns=patterns, batch_size=b,
                                 on_done=bar.update if bar is not None else None,
                                 on_step=(step_hook(c.name, cond, core)
                                          if step_hook is not None else None))
                dt = time.perf_counter() - t1
                timing.append({"controller": c.name, "condition": cond, "trials": n,
                               "seconds": dt, "build_and_compile_s": build_s,
                               "trials_per_s": n / dt})
                adv_label = adversary.label if adv_policy is not None else ""
                meta = {"controller": c.name, "method": c.method, "group": c.group,
                        "kind": c.kind, "n_iter": "" if c.n_iter is None else c.n_iter,
                        "run_seed": "" if c.seed is None else c.seed, "condition": cond,
                        "adversary": adv_label}
                for i in range(n):
                    row = dict(meta)
                    for k, v in res.items():
                        row["trial_seed" if k == "seed" else k] = v[i].item() \
                            if hasattr(v[i], "item") else v[i]
                    rows.append(row)
    finally:
        if bar is not None:
            bar.close()
    eval_s = time.perf_counter() - t_start

    write_trials(out / "trials.csv", rows, TRIAL_COLUMNS)
    _write_controllers(out / "controllers.csv", controllers)
    adv_note = []
    if adversary is not None:
        adv_note = [f"Adversarial condition: evaluation adversary {adversary.run_dir} "
                    f"(iteration {adversary.iteration}, train.mode={adversary.train_mode})."]
    files = []
    tables = [per_policy_table(rows, cfg.conditions, adv_note),
              per_method_table(rows, cfg.conditions, adv_note),
              failure_causes_table(rows, cfg.conditions, adv_note),
              rl_vs_uic_table(rows, cfg.conditions, adv_note)]
    for t in tables:
        files += t.write(out / "tables")

    example: dict[str, Any] = {}
    if cfg.figures or cfg.example.enabled:
        (out / "figures").mkdir(exist_ok=True)
    if cfg.figures:
        from cz150_marl.evaluation import figures as F

        for cond in cfg.conditions:
            files.append(F.distribution_figure(rows, cond, out / "figures" /
                                               f"distributions_{cond}.png"))
        files.append(F.rl_vs_uic_figure(rows, cfg.conditions, out / "figures" / "rl_vs_uic.png"))
    if cfg.example.enabled:
        example, ex_files = _example(cfg, controllers, rows, adversary, device, out,
                                     example_condition)
        files += ex_files

    record = {
        "config": _jsonable(cfg.to_dict()),
        "controllers": [c.row() for c in controllers],
        "adversary": adversary.record() if adversary else None,
        "conditions": list(cfg.conditions), "n_trials": n, "base_seed": cfg.base_seed,
        "timing": timing, "total_s": eval_s, "example": example, "warnings": notes,
        "files": [str(Path(f).relative_to(out)) for f in files]
        + ["trials.csv", "controllers.csv", "evaluation.json"],
        "platform": {"torch": torch.__version__, "python": platform.python_version(),
                     "threads": torch.get_num_threads(), "device": str(device)},
        "summary": [r for r in tables[1].rows],
    }
    (out / "evaluation.json").write_text(json.dumps(_jsonable(record), indent=2))
    print(_summary(record, tables[1], out))
    return record


def _warm_up(core: Any, b: int, clip_flags: set[bool]) -> None:
    """One step on a throw-away batch so that compilation is not timed with the trials (one
    per ``clip_action`` value of the policies: the UIC's unclipped step is a graph of its own).
    """
    seeds = torch.arange(b, device=core.device)
    st = core.initial_state(seeds, torch.zeros_like(seeds))
    act = torch.zeros(b, 4, dtype=core.dtype, device=core.device)
    adv = torch.zeros(b, 6, dtype=core.dtype, device=core.device)
    with torch.no_grad():
        for clip in sorted(clip_flags):
            core.step(st, act, adv, clip)


def _example(cfg: EvalConfig, controllers: list[Controller], rows: list[dict[str, Any]],
             adversary: AdversaryInfo | None, device: torch.device, out: Path,
             condition: str) -> tuple[dict[str, Any], list[Path]]:
    from cz150_marl.evaluation import figures as F

    ex = cfg.example
    chosen = _pick_example(cfg, controllers, rows, condition)
    cores = _Cores(cfg, condition, device, compile=False)
    seed = cfg.base_seed + ex.trial
    adv = adversary.policy if condition == "adversarial" and adversary else None
    records = {}
    for c in chosen:
        core = cores.for_controller(c)
        records[c.name] = record_episode(core, c.factory(1, core.cfg, cfg.aircraft, device),
                                         seed, tuple(ex.pattern),
                                         adversary=cores.adversary_for(core, adv))
    arrays = {}
    for name, rec in records.items():
        for f in dataclasses.fields(rec):
            v = getattr(rec, f.name)
            if isinstance(v, np.ndarray):
                arrays[f"{name}/{f.name}"] = v
    np.savez_compressed(out / "example_episode.npz", **arrays)
    files = [out / "example_episode.npz"]
    if cfg.figures:
        files.append(F.example_states_figure(records, out / "figures" / "example_states.png"))
        files.append(F.example_delta_c_figure(records, out / "figures" / "example_delta_c.png"))
    info = {"pattern": list(ex.pattern), "condition": condition, "seed": seed,
            "controllers": list(records),
            "adversary": adversary.label if adv is not None else "",
            "episodes": {n: {"steps": int(r.action.shape[0]), "terminated": r.terminated,
                             "mpe": float(np.mean(r.path_error[1:])),
                             "maxpe": float(np.max(r.path_error[1:]))}
                         for n, r in records.items()}}
    return info, files


def _write_controllers(path: Path, controllers: list[Controller]) -> None:
    import csv

    with open(path, "w", newline="") as fh:
        rows = [c.row() for c in controllers]
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        v = float(obj)
        return v if math.isfinite(v) else None
    if isinstance(obj, (np.bool_,)):
        return bool(obj)
    if isinstance(obj, Path):
        return str(obj)
    return obj


def _summary(record: dict[str, Any], per_method: Any, out: Path) -> str:
    lines = ["", "=" * 78, f"Evaluation: {record['n_trials']} trials per controller and "
             f"condition ({', '.join(record['conditions'])}) -> {out}"]
    adv = record["adversary"]
    if adv:
        lines.append(f"adversary: {adv['run_dir']} (iteration {adv['iteration']}, "
                     f"train.mode={adv['train_mode']}, {adv['source']})")
    lines.append(f"{'method':<28}{'condition':<13}{'MPE':>8}{'MaxPE':>8}{'effort':>9}"
                 f"{'failed':>9}")
    for r in per_method.rows:
        lines.append(f"{r['group'][:27]:<28}{r['condition']:<13}{r['mpe_mean']:>8.2f}"
                     f"{r['maxpe_mean']:>8.2f}{r['effort_mean']:>9.2f}"
                     f"{100 * r['failure_rate']:>8.1f}%")
    for t in record["timing"]:
        lines.append(f"time {t['controller']} / {t['condition']}: {t['seconds']:.1f} s "
                     f"for {t['trials']} trials (+{t['build_and_compile_s']:.1f} s env build "
                     f"and compile per condition)")
    for w in record["warnings"]:
        lines.append(f"warning: {w}")
    lines.append("=" * 78)
    return "\n".join(lines)
