"""RARL trainer (paper III-E, Algorithm 1): TorchRL collector, one ClipPPOLoss per agent.

Every training object is a dict keyed by agent group (``actor``, ``critic``, ``loss``, ``gae``,
``optim``); the schedule only decides which group trains now:

    for i in 1..N_iter:
        for group in trained_groups:        # rarl: aircraft, then adversary
            batch = collect n_envs x n_steps with every policy acting, the others frozen
            PPO(batch, group)                # GAE + n_epochs of minibatch ClipPPOLoss steps
            checkpoint (iteration, next phase, weights, optimizers, RNG) atomically

``stochastic`` trains the aircraft alone under stochastic Delta_C; ``adversary_vs_uic`` trains
an adversary against the fixed UIC controller. A run directory holds ``config.yaml``,
``checkpoints/last.pt`` (rewritten after every phase) and ``checkpoints/iter_XXXX.pt`` (every
``save_every`` iterations and at the end), ``metrics.csv``, ``tb/`` and ``policies/<group>.pt``
(deterministic policies for :func:`cz150_marl.training.models.load_policy`).

Resuming (same run directory): weights, optimizers, iteration, phase and RNG states are
restored; the environments restart fresh episodes (re-seeded from the iteration), since a
collector's in-flight episodes are not part of a checkpoint.
"""

from __future__ import annotations

import csv
import logging
import math
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictSequential
from torchrl.collectors import Collector
from torchrl.envs.utils import ExplorationType, set_exploration_type
from torchrl.objectives import ClipPPOLoss
from torchrl.objectives.value import GAE

from cz150_marl.envs.torchrl_env import Cz150TorchRLEnv
from cz150_marl.training.checkpoint import atomic_save, load_file, rng_state, set_rng_state
from cz150_marl.training.config import RunConfig
from cz150_marl.training.models import (
    DeterministicPolicy,
    MirrorPolicyNet,
    make_actor,
    make_critic,
    policy_net,
    save_policy,
    smoothness_penalty,
)
from cz150_marl.training.update import (
    compiled_update_step,
    eager_update_step,
    init_adam_state,
    loss_keys,
)

__all__ = ["Trainer", "CHECKPOINT_VERSION", "EVAL_BASE_SEED"]

CHECKPOINT_VERSION = 1
#: First env seed of the learning-curve trials (apart from evaluate.py's and learning_check's).
EVAL_BASE_SEED = 3_000_000
log = logging.getLogger(__name__)
#: Learning-curve columns of metrics.csv (NaN in the rows of iterations not evaluated).
EVAL_KEYS = ("eval/mpe", "eval/maxpe", "eval/failure_rate", "eval/full_mpe", "time/eval_s")
#: ``train.validation_adversary``: the same trials under that frozen adversary.
ADV_EVAL_KEYS = ("eval/adv_mpe", "eval/adv_maxpe", "eval/adv_failure_rate")
#: ``train.select_best``: the learning-curve score, each T1 target (docs/learning.md) as 1.
SELECT_SCALE = {"eval/mpe": 3.0, "eval/maxpe": 8.0, "eval/failure_rate": 0.02}
SELECT_KEYS = ("eval/score", "eval/best_iteration")


def selection_score(point: dict[str, float]) -> float:
    """``mpe / 3 m + maxpe / 8 m + failure_rate / 0.02`` of a learning-curve point (lower is
    better), plus the same terms of its adversarial trials when it has them
    (``train.validation_adversary``: ``eval/adv_*``).
    """
    score = sum(point[k] / v for k, v in SELECT_SCALE.items())
    for k, v in SELECT_SCALE.items():
        adv = k.replace("eval/", "eval/adv_")
        if adv in point:
            score += point[adv] / v
    return score


def _env_seed(seed: int, iteration: int) -> int:
    return (int(seed) * 1_000_003 + 7919 * int(iteration)) % (2**31 - 1)


class Trainer:
    """Runs one training job in ``run_dir`` (see the module docstring).

    Args:
        cfg: the run configuration.
        run_dir: output directory (created).
        fixed_policy: policy of the group that does not learn (``adversary_vs_uic``,
            ``adversary_vs_policy``, ``aircraft_vs_adversaries``); built from the shipped UIC
            controllers or from ``train.opponents`` when None.
        plain_progress: report progress as a log line every ~5 % of the run instead of a
            tqdm bar even on a terminal (``logging.progress``; the members of a population,
            :mod:`cz150_marl.training.population`, share one terminal).
    """

    def __init__(self, cfg: RunConfig, run_dir: str | Path, fixed_policy: Any = None,
                 plain_progress: bool = False) -> None:
        self.cfg = cfg
        self.plain_progress = plain_progress
        self.run_dir = Path(run_dir)
        self.run_dir.mkdir(parents=True, exist_ok=True)
        self.ckpt_dir = self.run_dir / "checkpoints"
        self.device = torch.device(cfg.train.device)
        if cfg.train.num_threads > 0:
            torch.set_num_threads(cfg.train.num_threads)
        torch.manual_seed(cfg.seed)
        self.groups = cfg.trained_groups
        opponents = {}
        if cfg.fixed_opponent is not None:
            group, source = cfg.fixed_opponent
            if fixed_policy is None and source == "uic":
                from cz150_marl.baselines.uic import load_uic_policy

                fixed_policy = load_uic_policy(cfg.train.uic_controllers or None,
                                               num_envs=cfg.train.n_envs, config=cfg.env,
                                               aircraft=cfg.aircraft, device=self.device)
            elif fixed_policy is None:  # without touching the seeded stream of this run
                with torch.random.fork_rng(devices=[]):
                    fixed_policy = self._load_opponents(group)
            opponents[group] = fixed_policy
        self.opponents = opponents
        self.iteration, self.phase = 0, 0
        # ppo.critic_observation=privileged: the critics read the observation + hidden variables
        self.privileged = cfg.ppo.critic_observation == "privileged"
        self.env = self._make_env(_env_seed(cfg.seed, 0))
        p = cfg.ppo
        self.actor, self.critic, self.loss, self.gae, self.optim = {}, {}, {}, {}, {}
        for g in self.env.groups:
            od, ad = self.env.core.obs_dim[g], self.env.core.act_dim[g]
            self.actor[g] = make_actor(g, od, ad, p.hidden, p.log_std_init).to(self.device)
            extra, key = ((self.env.core.privileged_dim, "critic_observation") if self.privileged
                          else (0, "observation"))
            self.critic[g] = make_critic(g, od + extra, p.hidden, key).to(self.device)
        for g in self.groups:
            loss = ClipPPOLoss(
                self.actor[g], self.critic[g], clip_epsilon=p.clip_epsilon,
                entropy_bonus=p.ent_coef > 0, entropy_coeff=p.ent_coef, critic_coeff=p.vf_coef,
                loss_critic_type="l2", normalize_advantage=p.normalize_advantage,
            )
            keys = dict(action=(g, "action"), sample_log_prob=(g, "action_log_prob"),
                        value=(g, "state_value"), advantage=(g, "advantage"),
                        value_target=(g, "value_target"), reward=(g, "reward"),
                        done=(g, "done"), terminated=(g, "terminated"))
            loss.set_keys(**keys)
            self.loss[g] = loss
            gae = GAE(gamma=p.gamma, lmbda=p.gae_lambda, value_network=self.critic[g],
                      vectorized=False)
            gae.set_keys(**{k: v for k, v in keys.items() if k not in ("action",)})
            self.gae[g] = gae
            params = list(self.actor[g].parameters()) + list(self.critic[g].parameters())
            self.optim[g] = torch.optim.Adam(params, lr=p.lr, eps=p.adam_eps)
            if p.lr_schedule != "constant":  # a tensor the compiled update reads every call
                self.optim[g].param_groups[0]["lr"] = torch.tensor(float(p.lr))
        self._update_step = {g: self._make_update_step(g) for g in self.groups}
        self.metrics_path = self.run_dir / "metrics.csv"
        self._tb = None
        self._episode_return = torch.zeros(cfg.train.n_envs)
        self._collector: Collector | None = None
        self._iter: Iterator | None = None
        # metrics of the phases done in the current iteration (checkpointed with them, so a
        # run killed between phases still logs a complete row for that iteration)
        self._pending: dict[str, Any] = {}
        self._eval_core = None
        self._adv_eval = None  # (core, adversary) of train.validation_adversary
        self._best = {"score": math.inf, "iteration": 0}  # train.select_best

    # ----------------------------------------------------------------- set-up
    def _make_env(self, seed: int) -> Cz150TorchRLEnv:
        cfg = self.cfg
        return Cz150TorchRLEnv(cfg.train.n_envs, cfg.train_env,
                               cfg.train_aircraft_at(self.iteration), self.device,
                               opponents=self.opponents, compile_core=cfg.train.compile_env,
                               seed=seed, info_keys=("path_error",),
                               critic_observation=self.privileged)

    def _adversary_envs(self) -> int:
        """Envs in which the adversary acts in the aircraft's phase (``train.adversary_share``)."""
        n = self.cfg.train.n_envs
        return n if self.cfg.train.adversary_share >= 1.0 else max(
            1, round(self.cfg.train.adversary_share * n))

    def _load_frozen(self, spec: str, group: str, key: str) -> Any:
        """The deterministic ``group`` policy of ``spec`` (a run directory: its final policy;
        or a checkpoint / policy file inside one); it must observe what this run's env gives
        ``group``. ``key`` names the setting in errors.
        """
        from cz150_marl.envs.channels import ADVERSARY_OBS_NAMES
        from cz150_marl.evaluation.policies import load_group_policy

        path = Path(spec)
        if path.is_file():  # a checkpoint or policy file inside a run directory
            run, ckpt = path.parent.parent, str(path)
        elif path.is_dir():
            run, ckpt = path, "final"
        else:
            raise FileNotFoundError(f"{key}: {spec} is neither a run directory nor a "
                                    "checkpoint file")
        pol, it, used = load_group_policy(run, ckpt, group, self.device)
        env = self.cfg.env
        want = len(env.aircraft_obs_names if group == "aircraft" else ADVERSARY_OBS_NAMES)
        if pol.net.obs_dim != want:
            raise ValueError(f"{key}: the {group} of {used} observes {pol.net.obs_dim} "
                             f"channels, this run's env gives it {want} (use that run's env "
                             "settings)")
        log.info("frozen %s (%s): %s (iteration %d)", group, key, used, it)
        return pol

    def _load_opponents(self, group: str) -> Any:
        """The frozen ``group`` policy of ``train.opponents`` (several: a :class:`BlockPolicy`
        over the adversary's envs).
        """
        from cz150_marl.envs.policy import BlockPolicy

        policies = [self._load_frozen(s, group, "train.opponents")
                    for s in self.cfg.train.opponents]
        if len(policies) == 1:
            return policies[0]
        return BlockPolicy(policies, self.cfg.train.n_envs, self._adversary_envs())

    def _sync_env_box(self) -> bool:
        """Rebuild the training envs when this iteration's Delta_C box
        (``train.uncertainty_scale`` from ``train.uncertainty_scale_from``) is not theirs;
        True when it did (the collector must then be restarted).
        """
        if self.cfg.train_aircraft_at(self.iteration) == self.env.core.params:
            return False
        if self._collector is not None:
            self._collector.shutdown()
            self._collector = None
        self.env = self._make_env(_env_seed(self.cfg.seed, self.iteration))
        log.info("iteration %d: training envs rebuilt with the Delta_C box scaled by %g",
                 self.iteration, self.cfg.train.uncertainty_scale)
        return True

    def _start_collector(self) -> None:
        """(Re)build the collector; the env is re-seeded from the current iteration."""
        if self._collector is not None:
            self._collector.shutdown()
        self.env.set_seed(_env_seed(self.cfg.seed, self.iteration))
        policy = TensorDictSequential(*[self.actor[g] for g in self.env.groups])
        self._collector = Collector(
            self.env, policy, frames_per_batch=self.cfg.train.n_envs * self.cfg.ppo.n_steps,
            total_frames=-1, exploration_type=ExplorationType.RANDOM,
            auto_register_policy_transforms=False,
            # no trajectory ids (unused), no per-step policy output checks, optionally the
            # policy compiled (per-step cost: docs/benchmarks.md)
            track_traj_ids=False, trust_policy=True,
            compile_policy=bool(self.cfg.train.compile_policy),
        )
        self._iter = iter(self._collector)
        self._episode_return.zero_()

    def _set_adversary_mask(self, g: str) -> None:
        """``train.adversary_share`` < 1: in the aircraft's phase of ``rarl`` and
        ``aircraft_vs_adversaries`` only the first round(share * n_envs) envs face the
        adversary, the rest stochastic Delta_C.
        """
        if (self.cfg.train.mode not in ("rarl", "aircraft_vs_adversaries")
                or self.cfg.train.adversary_share >= 1.0):
            return
        if g == "aircraft":
            n = self.cfg.train.n_envs
            k = self._adversary_envs()
            self.env.set_adversary_mask(torch.arange(n, device=self.device) < k)
        else:
            self.env.set_adversary_mask(None)

    def _make_update_step(self, g: str):
        make = compiled_update_step if self.cfg.train.compile_update else eager_update_step
        split = (len(list(self.actor[g].parameters())) if self.cfg.ppo.separate_grad_clip
                 else None)
        p = self.cfg.ppo
        reg = (smoothness_penalty(policy_net(self.actor[g]), p.smoothness, p.smoothness_sigma)
               if p.smoothness > 0 else None)
        return make(self.loss[g], self.optim[g], g, p.max_grad_norm, split, reg,
                    self.privileged)

    # ---------------------------------------------------------------- updates
    def learning_rate(self) -> float:
        """The learning rate of the current iteration (``ppo.lr_schedule``)."""
        p = self.cfg.ppo
        if p.lr_schedule == "linear":
            return p.lr * max(0.0, 1.0 - self.iteration / self.cfg.train.n_iter)
        return p.lr

    def _schedule_lr(self, g: str) -> None:
        if self.cfg.ppo.lr_schedule == "constant":
            return
        grp = self.optim[g].param_groups[0]
        if not isinstance(grp["lr"], torch.Tensor):  # e.g. after loading an older checkpoint
            grp["lr"] = torch.tensor(float(grp["lr"]))
            self._update_step[g] = self._make_update_step(g)
        grp["lr"].fill_(self.learning_rate())

    def ppo_update(self, g: str, batch: TensorDictBase) -> dict[str, float]:
        """GAE then n_epochs x minibatches of ClipPPOLoss for group g only."""
        p = self.cfg.ppo
        self._schedule_lr(g)
        with torch.no_grad():
            self.gae[g](batch)
        # Only what ClipPPOLoss reads: indexing the full rollout (next states, infos, the other
        # group) per minibatch would dominate the update.
        keys = loss_keys(g, self.privileged)
        data = batch.reshape(-1).select(*keys).contiguous()
        n = data.shape[0]
        mbs = p.minibatch_size
        n_mb = n // mbs
        acc = torch.zeros(5)
        steps = 0
        for _ in range(p.n_epochs):
            perm = torch.randperm(n, device=data.device)
            shuffled = [data.get(k)[perm] for k in keys]  # one gather per epoch
            for i in range(n_mb):
                sub = [t[i * mbs:(i + 1) * mbs] for t in shuffled]
                acc += torch.stack(self._update_step[g](*sub))
                steps += 1
        acc /= max(steps, 1)
        value = batch.get((g, "state_value")).reshape(-1)
        target = batch.get((g, "value_target")).reshape(-1)
        var = target.var()
        ev = float(1.0 - (target - value).var() / var) if var > 0 else float("nan")
        log_std = policy_net(self.actor[g]).log_std.detach()
        entropy = float((0.5 + 0.5 * math.log(2 * math.pi) + log_std).sum())
        return {
            f"train/{g}/loss_objective": float(acc[0]),
            f"train/{g}/loss_critic": float(acc[1]),
            f"train/{g}/approx_kl": float(acc[2]),
            f"train/{g}/clip_fraction": float(acc[3]),
            f"train/{g}/grad_norm": float(acc[4]),
            f"train/{g}/explained_variance": ev,
            f"train/{g}/entropy": entropy,
            f"train/{g}/std": float(log_std.exp().mean()),
            f"train/{g}/lr": self.learning_rate(),
        }

    def rollout_stats(self, g: str, batch: TensorDictBase) -> dict[str, float]:
        """Per-step reward, path error and completed-episode returns of a batch."""
        grp = self.env.groups[0]
        reward = batch.get(("next", grp, "reward")).reshape(batch.shape)
        if grp != "aircraft":
            reward = -reward
        done = batch.get(("next", "done")).reshape(batch.shape)
        path_err = batch.get(("next", grp, "info", "path_error")).reshape(batch.shape)
        term = batch.get(("next", "terminated")).reshape(batch.shape)
        returns = []
        ret = self._episode_return
        for t in range(reward.shape[1]):
            ret = ret + reward[:, t].cpu()
            d = done[:, t].cpu()
            if d.any():
                returns.extend(ret[d].tolist())
                ret = torch.where(d, torch.zeros_like(ret), ret)
        self._episode_return = ret
        n_done = int(done.sum())
        return {
            f"rollout/{g}/reward_per_step": float(reward.mean()),
            f"rollout/{g}/path_error_mean": float(path_err.mean()),
            f"rollout/{g}/path_error_max": float(path_err.max()),
            f"rollout/{g}/episodes": n_done,
            f"rollout/{g}/failure_rate": float(term.sum()) / max(n_done, 1),
            f"rollout/{g}/episode_return": (sum(returns) / len(returns)) if returns
            else float("nan"),
        }

    def learning_curve_point(self) -> dict[str, float]:
        """Fly the deterministic aircraft policy on the fixed learning-curve trials.

        ``train.eval_trials`` trials (env seeds ``EVAL_BASE_SEED + k``, patterns cycled) under
        stochastic uncertainty with the run's disturbances, compiled when
        ``train.compile_env``. Returns ``eval/mpe``, ``eval/maxpe`` (means over trials, m),
        ``eval/failure_rate`` and ``eval/full_mpe`` (an early termination counts the
        termination threshold for the rest of the nominal episode); with
        ``train.validation_adversary`` also ``eval/adv_mpe``, ``eval/adv_maxpe`` and
        ``eval/adv_failure_rate`` of the same trials under that frozen adversary. Empty when
        the run trains no aircraft. Torch's global random stream is restored afterwards
        (building networks to load a frozen adversary draws from it), so the learning curve
        never changes the training that follows.
        """
        if "aircraft" not in self.groups:
            return {}
        with torch.random.fork_rng(devices=[]):
            return self._learning_curve_point()

    def _learning_curve_point(self) -> dict[str, float]:
        from cz150_marl.evaluation.metrics import full_episode_mpe
        from cz150_marl.evaluation.trials import make_core, run_trials, trial_patterns, trial_seeds

        cfg = self.cfg
        if self._eval_core is None:
            # compiled with the env (one static batch of eval_trials): eager, a point of 200
            # trials would cost more than the iterations between two points
            self._eval_core = make_core(cfg.env, "stochastic", cfg.aircraft,
                                        compile=cfg.train.compile_env)
        core = self._eval_core
        n = cfg.train.eval_trials
        net = policy_net(self.actor["aircraft"])
        policy = DeterministicPolicy(net)
        res = run_trials(core, policy, trial_seeds(n, EVAL_BASE_SEED),
                         patterns=trial_patterns(core, n, "cycle"), batch_size=n)
        full = full_episode_mpe(res, cfg.env.termination.max_path_error)
        point = {"eval/mpe": float(res["mpe"].mean()), "eval/maxpe": float(res["maxpe"].mean()),
                 "eval/failure_rate": float(res["failed"].mean()),
                 "eval/full_mpe": float(full.mean())}
        if cfg.train.validation_adversary:
            if self._adv_eval is None:
                self._adv_eval = (
                    make_core(cfg.env, "adversarial", cfg.aircraft,
                              compile=cfg.train.compile_env),
                    self._load_frozen(cfg.train.validation_adversary, "adversary",
                                      "train.validation_adversary"))
            core, adversary = self._adv_eval
            res = run_trials(core, policy, trial_seeds(n, EVAL_BASE_SEED), adversary=adversary,
                             patterns=trial_patterns(core, n, "cycle"), batch_size=n)
            point.update({"eval/adv_mpe": float(res["mpe"].mean()),
                          "eval/adv_maxpe": float(res["maxpe"].mean()),
                          "eval/adv_failure_rate": float(res["failed"].mean())})
        return point

    # ------------------------------------------------------------ checkpoints
    def state_dict(self) -> dict[str, Any]:
        return {
            "version": CHECKPOINT_VERSION,
            "iteration": self.iteration,
            "phase": self.phase,
            "config": self.cfg.to_dict(),
            "actor": {g: m.state_dict() for g, m in self.actor.items()},
            "critic": {g: m.state_dict() for g, m in self.critic.items()},
            "optim": {g: o.state_dict() for g, o in self.optim.items()},
            "rng": rng_state(),
            "pending_metrics": dict(self._pending),
            "best": dict(self._best),
        }

    def save_checkpoint(self, numbered: bool = False) -> Path:
        blob = self.state_dict()
        path = self.ckpt_dir / "last.pt"
        atomic_save(blob, path)
        if numbered:
            atomic_save(blob, self.ckpt_dir / f"iter_{self.iteration:04d}.pt")
        return path

    def _read_checkpoint(self, path: str | Path) -> dict[str, Any]:
        blob = load_file(path, self.device)
        if blob.get("version") != CHECKPOINT_VERSION or "actor" not in blob:
            raise ValueError(f"{path}: not a cz150_marl training checkpoint "
                             f"(version {blob.get('version')!r})")
        return blob

    def load_checkpoint(self, path: str | Path) -> None:
        blob = self._read_checkpoint(path)
        try:
            for g, m in self.actor.items():
                m.load_state_dict(blob["actor"][g])
                self.critic[g].load_state_dict(blob["critic"][g])
            for g, o in self.optim.items():
                o.load_state_dict(blob["optim"][g])
                if self.cfg.train.compile_update:
                    init_adam_state(o)  # state the compiled step reads (if none was saved)
        except (KeyError, RuntimeError) as exc:
            raise ValueError(f"{path}: checkpoint does not match this configuration "
                             f"({type(exc).__name__}: {exc})") from exc
        self.iteration, self.phase = int(blob["iteration"]), int(blob["phase"])
        self._pending = dict(blob.get("pending_metrics", {}))
        self._best = dict(blob.get("best", {"score": math.inf, "iteration": 0}))
        set_rng_state(blob["rng"])

    def init_weights(self, source: str | Path) -> list[str]:
        """``train.init_from``: copy the actor and critic weights of every group that both
        this run and the checkpoint ``source`` (a ``.pt`` file or a run directory) have;
        returns those groups. Optimiser state, iteration and random streams stay fresh. A
        source without the air data or the critic's hidden variables widens into this run's
        networks (:meth:`_widened`).
        """
        path = Path(source)
        if path.is_dir():
            for name in ("best.pt", "last.pt"):
                if (path / "checkpoints" / name).is_file():
                    path = path / "checkpoints" / name
                    break
            else:
                raise FileNotFoundError(f"train.init_from={source}: no checkpoints/best.pt or "
                                        f"checkpoints/last.pt in that run directory")
        if not path.is_file():
            raise FileNotFoundError(f"train.init_from={source}: no such checkpoint")
        blob = self._read_checkpoint(path)
        groups = [g for g in self.actor if g in blob["actor"] and g in blob["critic"]]
        if not groups:
            raise ValueError(f"train.init_from={source}: the checkpoint has none of this "
                             f"run's groups {list(self.actor)}")
        try:
            for g in groups:
                self.actor[g].load_state_dict(self._widened(g, "actor", blob["actor"][g]))
                self.critic[g].load_state_dict(self._widened(g, "critic", blob["critic"][g]))
        except RuntimeError as exc:
            raise ValueError(f"train.init_from={source}: its networks do not fit this run's "
                             f"(observation layout or ppo.hidden differ): {exc}") from exc
        log.info("initialised %s from %s", ", ".join(groups), path)
        return groups

    def _widened(self, g: str, net: str, state: dict[str, torch.Tensor]
                 ) -> dict[str, torch.Tensor]:
        """A source network fitted to a wider one: inputs this run has and the source lacks,
        all trailing (the air data, the path preview and the oracle channels, ``env.air_data``,
        ``env.path_preview``, ``env.oracle_delta_c``, the aircraft's last observation
        channels, in that order: a source without the last one, two or three of them; for a
        privileged critic, ``ppo.critic_observation=privileged``, the hidden variables after
        the observation), and hidden layers wider than the source's (``ppo.hidden``, layer by
        layer at least the source's widths). Every weight from a new input or a new hidden
        unit starts at zero and the new units' own input weights and biases keep this run's
        initialisation, so the warm-started network computes what the source did and learns
        to use the new inputs and units (function-preserving widening). Only a source that
        reads the observation without the new inputs is widened (a privileged source critic is
        loaded as it is); any other state dict is returned as it is.
        """
        core = self.env.core
        od = core.obs_dim[g]
        air, prev, orc = ((core.air_data_dim, core.preview_dim, core.oracle_dim)
                          if g == "aircraft" else (0, 0, 0))
        want_in = od + (core.privileged_dim if net == "critic" and self.privileged else 0)
        source_in = {od - orc, od - orc - prev, od - orc - prev - air}
        if net == "critic":
            source_in.add(od)
        own = (self.actor if net == "actor" else self.critic)[g].state_dict()
        out = dict(state)
        first = True
        for k, w in state.items():
            want = own.get(k)
            if want is None or want.dim() != w.dim() or w.dim() not in (1, 2):
                continue
            if w.dim() == 2:
                is_first, first = first, False
                if is_first:
                    fits = want.shape[1] == want_in and (w.shape[1] in source_in
                                                          or w.shape[1] == want_in)
                else:
                    fits = w.shape[1] <= want.shape[1]
                if not fits or w.shape[0] > want.shape[0] or w.shape == want.shape:
                    continue
                new = want.detach().clone()
                new[:, w.shape[1]:] = 0.0  # from new inputs / new hidden units
                new[:w.shape[0], :w.shape[1]] = w
                out[k] = new
            elif w.shape[0] < want.shape[0]:  # the bias of a widened layer
                new = want.detach().clone()
                new[:w.shape[0]] = w
                out[k] = new
        return out

    def save_policies(self) -> None:
        meta = {"config": self.cfg.to_dict(), "iteration": self.iteration}
        for g in self.env.groups:
            net = policy_net(self.actor[g])
            if g == "aircraft" and self.cfg.train.mirror_policy:
                net = MirrorPolicyNet.for_env(net, self.cfg.env, self.cfg.aircraft)
            save_policy(self.run_dir / "policies" / f"{g}.pt", net, {**meta, "group": g})

    # ---------------------------------------------------------------- logging
    def _log(self, row: dict[str, Any]) -> None:
        if self.cfg.logging.csv:
            new = not self.metrics_path.exists()
            with open(self.metrics_path, "a", newline="") as fh:
                writer = csv.DictWriter(fh, fieldnames=list(row))
                if new:
                    writer.writeheader()
                writer.writerow(row)
        if self.cfg.logging.tensorboard:
            if self._tb is None:
                try:
                    from torch.utils.tensorboard import SummaryWriter
                except ImportError:  # pragma: no cover - optional dependency
                    self._tb = False
                else:
                    self._tb = SummaryWriter(str(self.run_dir / "tb"))
            if self._tb:
                for k, v in row.items():
                    if isinstance(v, (int, float)) and k != "iteration" and math.isfinite(v):
                        self._tb.add_scalar(k, v, row["iteration"])
                self._tb.flush()

    # ------------------------------------------------------------------- run
    def run(self, resume: bool | None = None) -> dict[str, Any]:
        """Train until ``train.n_iter`` iterations are complete; returns the last metrics."""
        resume = self.cfg.resume if resume is None else resume
        last = self.ckpt_dir / "last.pt"
        if resume and last.exists():
            self.load_checkpoint(last)
            self._truncate_metrics()
        elif self.cfg.train.init_from and self.iteration == 0:
            self.init_weights(self.cfg.train.init_from)
        n_iter = self.cfg.train.n_iter
        bar, plain_every = None, 1
        if self.cfg.logging.progress:
            from tqdm.auto import tqdm

            # a live bar on a terminal; in a log file (SLURM, nohup) tqdm's carriage returns
            # would be noise, so there a plain line every ~5 % of the run instead
            bar = tqdm(total=n_iter, initial=self.iteration, desc=self.cfg.train.mode, unit="it",
                       dynamic_ncols=True, disable=True if self.plain_progress else None)
            if bar.disable:
                bar = None
                plain_every = max(1, n_iter // 20)
        row: dict[str, Any] = {}
        t_run = time.perf_counter()
        self._sync_env_box()
        self._start_collector()
        pending = self._pending
        try:
            while self.iteration < n_iter:
                if self.phase == 0 and self._sync_env_box():
                    self._start_collector()
                g = self.groups[self.phase]
                self._set_adversary_mask(g)
                t0 = time.perf_counter()
                with set_exploration_type(ExplorationType.RANDOM):
                    batch = next(self._iter)
                t1 = time.perf_counter()
                pending.update(self.rollout_stats(g, batch))
                pending.update(self.ppo_update(g, batch))
                t2 = time.perf_counter()
                frames = batch.numel()
                pending[f"time/{g}/collect_s"] = t1 - t0
                pending[f"time/{g}/update_s"] = t2 - t1
                pending[f"time/{g}/env_steps_per_s"] = frames / max(t1 - t0, 1e-9)
                self.phase += 1
                if bar is not None:
                    err = pending[f"rollout/{g}/path_error_mean"]
                    bar.set_postfix(phase=g, path_err=f"{err:.2f}",
                                    sps=f"{frames / max(t1 - t0, 1e-9):,.0f}")
                if self.phase == len(self.groups):
                    self.phase = 0
                    self.iteration += 1
                    every = self.cfg.train.eval_every
                    row = {"iteration": self.iteration}
                    if every > 0 and "aircraft" in self.groups:
                        row.update(dict.fromkeys(EVAL_KEYS, float("nan")))
                        if self.cfg.train.validation_adversary:
                            row.update(dict.fromkeys(ADV_EVAL_KEYS, float("nan")))
                        if self.cfg.train.select_best:
                            row.update(dict.fromkeys(SELECT_KEYS, float("nan")))
                        if self.iteration % every == 0 or self.iteration == n_iter:
                            t3 = time.perf_counter()
                            point = self.learning_curve_point()
                            pending.update(point)
                            pending["time/eval_s"] = time.perf_counter() - t3
                            if self.cfg.train.select_best:
                                pending.update(self._select(point))
                    row.update(pending)
                    pending.clear()
                    self._log(row)
                    self.save_checkpoint(numbered=(self.iteration % self.cfg.train.save_every
                                                   == 0 or self.iteration == n_iter))
                    self.save_policies()
                    if bar is not None:
                        bar.update(1)
                    elif self.cfg.logging.progress and (self.iteration % plain_every == 0
                                                        or self.iteration == n_iter):
                        err = next((v for k, v in row.items()
                                    if k.endswith("/path_error_mean")), float("nan"))
                        log.info("%s %d/%d  path_err %.2f m  %.0f s", self.cfg.train.mode,
                                 self.iteration, n_iter, err, time.perf_counter() - t_run)
                else:
                    self.save_checkpoint()
        finally:
            if bar is not None:
                bar.close()
            if self._collector is not None:
                self._collector.shutdown()
                self._collector = None
            if self._tb:
                self._tb.close()
        if self.cfg.train.select_best and (self.ckpt_dir / "best.pt").is_file():
            self.load_checkpoint(self.ckpt_dir / "best.pt")  # the run delivers the best policy
        self.save_policies()
        return row

    @property
    def best(self) -> dict[str, float]:
        """``train.select_best``: the best learning-curve score so far and its iteration."""
        return dict(self._best)

    def _select(self, point: dict[str, float]) -> dict[str, float]:
        """``train.select_best``: keep the iteration's weights in ``checkpoints/best.pt`` when
        its learning-curve score beats the best so far; the score and best iteration logged.
        """
        score = selection_score(point)
        if score < self._best["score"]:
            self._best = {"score": score, "iteration": self.iteration}
            atomic_save(self.state_dict(), self.ckpt_dir / "best.pt")
        return {"eval/score": score, "eval/best_iteration": float(self._best["iteration"])}

    def _truncate_metrics(self) -> None:
        """Drop metric rows past the restored iteration (a kill between log and checkpoint)."""
        if not self.metrics_path.exists():
            return
        with open(self.metrics_path, newline="") as fh:
            rows = list(csv.DictReader(fh))
        keep = [r for r in rows if int(float(r["iteration"])) <= self.iteration]
        if len(keep) != len(rows):
            with open(self.metrics_path, "w", newline="") as fh:
                writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
                writer.writeheader()
                writer.writerows(keep)
