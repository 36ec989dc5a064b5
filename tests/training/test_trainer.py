"""Unit tests of the trainer: per-group isolation and determinism."""

from __future__ import annotations

import pytest
import torch

from cz150_marl.training.config import LoggingConfig, PPOConfig, RunConfig, TrainConfig
from cz150_marl.training.rarl import Trainer


def tiny_config(seed: int = 0, mode: str = "rarl") -> RunConfig:
    from cz150_marl.envs.config import EnvConfig

    unc = "adversarial" if mode == "rarl" else "stochastic"
    return RunConfig(
        env=EnvConfig(uncertainty=unc),
        train=TrainConfig(mode=mode, n_iter=1, n_envs=4, compile_env=False, compile_update=False),
        ppo=PPOConfig(n_steps=32, minibatch_size=32, n_epochs=2),
        logging=LoggingConfig(csv=False, tensorboard=False, progress=False),
        seed=seed,
    )


def collect(trainer: Trainer):
    trainer._start_collector()
    batch = next(trainer._iter)
    trainer._collector.shutdown()
    trainer._collector = None
    return batch


def params(module: torch.nn.Module) -> list[torch.Tensor]:
    return [p.detach().clone() for p in module.parameters()]


@pytest.mark.slow
def test_update_touches_only_its_group(tmp_path) -> None:
    tr = Trainer(tiny_config(), tmp_path)
    batch = collect(tr)
    frozen = params(tr.actor["adversary"]) + params(tr.critic["adversary"])
    moving = params(tr.actor["aircraft"]) + params(tr.critic["aircraft"])
    tr.ppo_update("aircraft", batch)
    after_frozen = params(tr.actor["adversary"]) + params(tr.critic["adversary"])
    after_moving = params(tr.actor["aircraft"]) + params(tr.critic["aircraft"])
    assert all(torch.equal(a, b) for a, b in zip(frozen, after_frozen, strict=True))
    assert any(not torch.equal(a, b) for a, b in zip(moving, after_moving, strict=True))
    # and the other way round
    batch = collect(tr)
    frozen = params(tr.actor["aircraft"]) + params(tr.critic["aircraft"])
    tr.ppo_update("adversary", batch)
    after = params(tr.actor["aircraft"]) + params(tr.critic["aircraft"])
    assert all(torch.equal(a, b) for a, b in zip(frozen, after, strict=True))


@pytest.mark.slow
def test_gae_writes_only_its_group(tmp_path) -> None:
    tr = Trainer(tiny_config(), tmp_path)
    batch = collect(tr)
    with torch.no_grad():
        tr.gae["aircraft"](batch)
    assert ("aircraft", "advantage") in batch.keys(True)
    assert "advantage" not in batch.keys()
    assert ("adversary", "advantage") not in batch.keys(True)
    adv_air = batch.get(("aircraft", "advantage")).clone()
    with torch.no_grad():
        tr.gae["adversary"](batch)
    assert torch.equal(batch.get(("aircraft", "advantage")), adv_air)
    # zero-sum: the adversary's rewards are the negative of the aircraft's
    assert torch.equal(batch.get(("next", "adversary", "reward")),
                       -batch.get(("next", "aircraft", "reward")))


@pytest.mark.slow
def test_same_seed_same_metrics(tmp_path) -> None:
    rows = []
    for i in range(2):
        tr = Trainer(tiny_config(seed=3), tmp_path / f"r{i}")
        rows.append(tr.run())
    keys = [k for k in rows[0] if not k.startswith("time/")]
    assert {k: rows[0][k] for k in keys} == {k: rows[1][k] for k in keys}
    other = Trainer(tiny_config(seed=4), tmp_path / "r2").run()
    assert other["train/aircraft/loss_critic"] != rows[0]["train/aircraft/loss_critic"]


def test_checkpoint_round_trip(tmp_path) -> None:
    tr = Trainer(tiny_config(), tmp_path)
    tr.iteration, tr.phase = 3, 1
    path = tr.save_checkpoint()
    tr2 = Trainer(tiny_config(), tmp_path / "other")
    tr2.load_checkpoint(path)
    assert (tr2.iteration, tr2.phase) == (3, 1)
    for g in ("aircraft", "adversary"):
        for a, b in zip(tr.actor[g].parameters(), tr2.actor[g].parameters(), strict=True):
            assert torch.equal(a, b)


def test_corrupt_checkpoint_is_named(tmp_path) -> None:

    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a checkpoint")
    tr = Trainer(tiny_config(), tmp_path / "run")
    with pytest.raises(ValueError, match="bad.pt"):
        tr.load_checkpoint(bad)


@pytest.mark.slow
def test_progress_without_a_terminal_logs_plain_lines(tmp_path, capsys, caplog) -> None:
    """Under pytest (no tty) tqdm disables itself; the trainer logs a plain line instead
    (logger ``cz150_marl.training.rarl``, level INFO; ``train.py``'s Hydra logging shows it)."""
    import dataclasses
    import logging

    cfg = tiny_config()
    cfg = dataclasses.replace(cfg, train=dataclasses.replace(cfg.train, n_iter=2),
                              logging=dataclasses.replace(cfg.logging, progress=True))
    with caplog.at_level(logging.INFO, logger="cz150_marl.training.rarl"):
        Trainer(cfg, tmp_path).run()
    text = caplog.text
    assert "rarl 1/2" in text and "rarl 2/2" in text and "path_err" in text
    assert "\r" not in capsys.readouterr().err


@pytest.mark.slow
def test_learning_curve_point_and_metrics_columns(tmp_path) -> None:
    """Every eval_every iterations (and at the end) the metrics row carries eval/*; other
    rows carry NaN there, so metrics.csv keeps one header."""
    import csv
    import dataclasses
    import math

    cfg = tiny_config(mode="stochastic")
    cfg = dataclasses.replace(
        cfg, train=dataclasses.replace(cfg.train, n_iter=3, eval_every=2, eval_trials=3),
        logging=LoggingConfig(csv=True, tensorboard=False, progress=False))
    tr = Trainer(cfg, tmp_path)
    point = tr.learning_curve_point()
    assert set(point) == {"eval/mpe", "eval/maxpe", "eval/failure_rate", "eval/full_mpe"}
    assert all(math.isfinite(v) for v in point.values())
    assert 0.0 <= point["eval/failure_rate"] <= 1.0
    assert point["eval/full_mpe"] >= point["eval/mpe"] - 1e-9
    tr.run()
    with open(tmp_path / "metrics.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [int(r["iteration"]) for r in rows] == [1, 2, 3]
    evaluated = [math.isfinite(float(r["eval/mpe"])) for r in rows]
    assert evaluated == [False, True, True]  # iteration 2 (every 2) and the last one
    # an adversary-only run has no aircraft to fly: no eval columns at all
    adv = Trainer(tiny_config(mode="rarl"), tmp_path / "adv")
    adv.groups = ("adversary",)
    assert adv.learning_curve_point() == {}


def test_eval_config_validation() -> None:

    with pytest.raises(ValueError, match="train.eval_every"):
        RunConfig(train=TrainConfig(eval_every=-1))
    with pytest.raises(ValueError, match="train.eval_trials"):
        RunConfig(train=TrainConfig(eval_every=5, eval_trials=0))


def _lr_config(schedule: str, compile_update: bool) -> RunConfig:
    import dataclasses

    cfg = tiny_config(mode="stochastic")
    return dataclasses.replace(
        cfg, train=dataclasses.replace(cfg.train, n_iter=4, compile_update=compile_update),
        ppo=dataclasses.replace(cfg.ppo, lr=1e-3, lr_schedule=schedule))


@pytest.mark.slow  # compiles
def test_linear_lr_schedule_anneals_and_compiled_equals_eager(tmp_path) -> None:
    """ppo.lr_schedule=linear: lr * (1 - i / n_iter) at iteration i, logged, the compiled
    update following it without recompiling per value (same weights as the eager update)."""

    runs = {}
    for compiled in (False, True):
        tr = Trainer(_lr_config("linear", compiled), tmp_path / f"c{compiled}")
        seen = []
        for i in range(3):
            tr.iteration = i
            batch = collect(tr)
            seen.append(tr.ppo_update("aircraft", batch)["train/aircraft/lr"])
            assert float(tr.optim["aircraft"].param_groups[0]["lr"]) == pytest.approx(seen[-1])
        assert seen == pytest.approx([1e-3, 7.5e-4, 5e-4])
        runs[compiled] = params(tr.actor["aircraft"])
    for a, b in zip(runs[False], runs[True], strict=True):
        torch.testing.assert_close(a, b, rtol=1e-4, atol=1e-6)
    const = Trainer(_lr_config("constant", False), tmp_path / "const")
    const.iteration = 2
    assert const.ppo_update("aircraft", collect(const))["train/aircraft/lr"] == 1e-3
    with pytest.raises(ValueError, match="lr_schedule"):
        _lr_config("cosine", False)


@pytest.mark.slow
def test_select_best_delivers_the_best_scoring_iterate(tmp_path) -> None:
    """train.select_best: checkpoints/best.pt holds the iterate with the lowest learning-curve
    score, the run's policies/aircraft.pt is that iterate, the metrics log the score."""
    import csv
    import dataclasses

    from cz150_marl.evaluation.policies import load_group_policy
    from cz150_marl.training.rarl import selection_score

    base = tiny_config(mode="stochastic")
    cfg = dataclasses.replace(
        base, train=dataclasses.replace(base.train, n_iter=4, eval_every=1, eval_trials=2,
                                        select_best=True),
        logging=dataclasses.replace(base.logging, csv=True))
    Trainer(cfg, tmp_path).run()
    rows = list(csv.DictReader(open(tmp_path / "metrics.csv")))
    scores = [float(r["eval/score"]) for r in rows]
    for r, s in zip(rows, scores, strict=True):
        assert s == pytest.approx(selection_score(
            {k: float(r[k]) for k in ("eval/mpe", "eval/maxpe", "eval/failure_rate")}))
    best_it = 1 + min(range(len(scores)), key=lambda i: scores[i])  # first minimum wins
    assert int(float(rows[-1]["eval/best_iteration"])) == best_it
    best = torch.load(tmp_path / "checkpoints" / "best.pt", weights_only=False)
    assert best["iteration"] == best_it and best["best"]["iteration"] == best_it
    pol, it, _ = load_group_policy(tmp_path, "final", "aircraft", cfg=cfg)
    pol_best, it_best, _ = load_group_policy(tmp_path, "best", "aircraft", cfg=cfg)
    assert it == it_best == best_it
    x = torch.rand(5, 30) * 2 - 1
    assert torch.equal(pol(x), pol_best(x))
    with pytest.raises(ValueError, match="select_best"):
        dataclasses.replace(cfg, train=dataclasses.replace(cfg.train, eval_every=0))


@pytest.mark.slow  # builds a trainer (over ~2 s)
def test_disturbance_scale_hardens_the_training_envs_only(tmp_path) -> None:
    """train.disturbance_scale multiplies the training envs' wind range and w20; the
    validation trials keep env.disturbances."""
    import dataclasses

    cfg = tiny_config(mode="stochastic")
    cfg = dataclasses.replace(cfg, train=dataclasses.replace(cfg.train, disturbance_scale=1.5,
                                                             eval_trials=2))
    d = cfg.env.disturbances
    tr = Trainer(cfg, tmp_path)
    trained = tr.env.core.cfg.disturbances
    assert trained.wind_speed == pytest.approx((1.5 * d.wind_speed[0], 1.5 * d.wind_speed[1]))
    assert trained.w20 == pytest.approx(1.5 * d.w20)
    assert trained.sensor_std == d.sensor_std and trained.max_delay == d.max_delay
    tr.learning_curve_point()
    assert tr._eval_core.cfg.disturbances == d
    plain = tiny_config()
    assert plain.train_env is plain.env  # scale 1: the env itself
    for bad in (0.0, -1.0, float("nan"), float("inf"), True):
        with pytest.raises(ValueError, match="train.uncertainty_scale"):
            RunConfig(train=TrainConfig(uncertainty_scale=bad))
    assert plain.train_aircraft is plain.aircraft


@pytest.mark.slow  # builds a trainer (over ~2 s)
def test_uncertainty_scale_widens_the_training_box_only(tmp_path) -> None:
    """train.uncertainty_scale multiplies the training envs' Delta_C amplitude box (rates
    unchanged): their initial Delta_C fill the wider box; the validation trials keep the
    aircraft's box."""
    import dataclasses

    import torch

    cfg = tiny_config(mode="stochastic")
    cfg = dataclasses.replace(cfg, train=dataclasses.replace(cfg.train, uncertainty_scale=1.5,
                                                             eval_trials=2))
    u = cfg.aircraft.uncertainty
    tr = Trainer(cfg, tmp_path)
    core = tr.env.core
    assert core.params.uncertainty.delta_max == pytest.approx([1.5 * v for v in u.delta_max])
    assert core.params.uncertainty.delta_min == pytest.approx([1.5 * v for v in u.delta_min])
    assert core.params.uncertainty.rate_max == u.rate_max
    seeds = torch.arange(512)
    dc = core.initial_state(seeds, torch.zeros_like(seeds))["delta_c"].double()
    hi = torch.tensor(u.delta_max, dtype=torch.float64)
    assert bool((dc.abs() <= 1.5 * hi * (1 + 1e-6)).all())
    assert bool((dc.abs() > hi).any(0).all())  # every channel leaves the unscaled box
    tr.learning_curve_point()
    assert tr._eval_core.params.uncertainty == u


@pytest.mark.slow  # builds a trainer (over ~2 s)
def test_uncertainty_scale_from_rebuilds_the_envs_at_that_iteration(tmp_path) -> None:
    """train.uncertainty_scale_from=1: iteration 0 trains in the aircraft's box, from 1 on in
    the scaled one, and a run resumed past it starts in the scaled box."""
    import dataclasses

    cfg = tiny_config(mode="stochastic")
    cfg = dataclasses.replace(cfg, train=dataclasses.replace(
        cfg.train, n_iter=2, uncertainty_scale=1.5, uncertainty_scale_from=1, eval_every=0))
    u = cfg.aircraft.uncertainty
    tr = Trainer(cfg, tmp_path)
    assert tr.env.core.params.uncertainty == u
    boxes = []
    original = tr.ppo_update

    def spy(g, batch):
        boxes.append((tr.iteration, tr.env.core.params.uncertainty.delta_max))
        return original(g, batch)

    tr.ppo_update = spy
    tr.run()
    assert boxes[0] == (0, u.delta_max)
    assert boxes[1][0] == 1
    assert boxes[1][1] == pytest.approx([1.5 * v for v in u.delta_max])
    more = dataclasses.replace(cfg, train=dataclasses.replace(cfg.train, n_iter=3))
    resumed = Trainer(more, tmp_path)
    resumed.run()
    assert resumed.iteration == 3
    assert resumed.env.core.params.uncertainty.delta_max == pytest.approx(
        [1.5 * v for v in u.delta_max])
    for bad in (-1, 1.5, True):
        with pytest.raises(ValueError, match="train.uncertainty_scale_from"):
            RunConfig(train=TrainConfig(uncertainty_scale_from=bad))
    for bad in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="train.disturbance_scale"):
            RunConfig(train=TrainConfig(disturbance_scale=bad))
