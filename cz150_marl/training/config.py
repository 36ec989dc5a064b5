"""Typed configuration of a training run; the defaults of the yaml groups in ``conf/``.

These dataclass defaults are the only copy: :mod:`cz150_marl.config_store` stores them as the
Hydra nodes that ``conf/`` extends (``python train.py --cfg job`` prints the result). Hydra's
DictConfig is converted once, in ``train.py``, by :func:`run_config_from_dict`; library
code only ever sees these dataclasses. Every invalid value fails at start-up with a
``ValueError`` naming its key.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

from cz150_marl.aircraft import AircraftParams, aircraft_from_dict
from cz150_marl.envs.config import FLIGHT_COMPUTERS, EnvConfig, env_config_from_dict

__all__ = ["PPOConfig", "TrainConfig", "LoggingConfig", "StageConfig", "RunConfig",
           "run_config_from_dict", "override_key", "TRAIN_MODES", "STAGE_RESERVED_KEYS",
           "STAGE_STARTS"]

#: Training modes: which agents learn and under which uncertainty.
TRAIN_MODES = {
    # mode: (env uncertainty, trained groups in update order,
    #        (fixed group, where its policy comes from) or None)
    "rarl": ("adversarial", ("aircraft", "adversary"), None),
    "stochastic": ("stochastic", ("aircraft",), None),
    "adversary_vs_uic": ("adversarial", ("adversary",), ("aircraft", "uic")),
    # best responses (docs/training.md, "Training against frozen opponents")
    "adversary_vs_policy": ("adversarial", ("adversary",), ("aircraft", "opponents")),
    "aircraft_vs_adversaries": ("adversarial", ("aircraft",), ("adversary", "opponents")),
}


LR_SCHEDULES = ("constant", "linear")
#: ``ppo.critic_observation``: the group's observation, or it and the game's hidden variables.
CRITIC_OBSERVATIONS = ("observation", "privileged")
#: ``train.population_policy``: what a population delivers (cz150_marl.training.population).
POPULATION_POLICIES = ("best", "ensemble")
#: Keys a stage's overrides may not set: the staged run sets them (cz150_marl.training.stages).
STAGE_RESERVED_KEYS = ("train.n_iter", "train.init_from", "stages")
#: ``stages[i].start``: which weights of the stage before a stage starts from.
STAGE_STARTS = ("best", "last")


@dataclass(frozen=True)
class PPOConfig:
    """PPO hyperparameters (paper Table III; SB3 defaults where the paper relied on them).

    Attributes:
        lr: Adam learning rate. adam_eps: Adam epsilon (SB3: 1e-5).
        n_steps: rollout length per env and per update. minibatch_size: samples per gradient
            step. n_epochs: passes over each rollout.
        gamma: discount. gae_lambda: GAE parameter. clip_epsilon: PPO clip range.
        ent_coef: entropy coefficient. vf_coef: value-loss coefficient (MSE loss, i.e. SB3's
            0.5 * mean((R - V)^2)). max_grad_norm: gradient clipping (global norm).
        normalize_advantage: per-minibatch advantage normalisation (SB3 default).
        separate_grad_clip: clip the actor's and the critic's gradients to ``max_grad_norm``
            each, instead of one global norm over both (SB3). With one norm the critic's
            gradient dominates; measured, clipping them separately did not help (docs/learning.md),
            so the default is SB3's one norm.
        hidden: hidden widths of every actor and critic MLP. log_std_init: initial log std.
        lr_schedule: ``constant`` (the paper, SB3's default) or ``linear``: the learning rate
            of iteration i is ``lr * (1 - i / train.n_iter)`` (SB3's linear schedule, per
            iteration), an option of this project (docs/learning.md).
        smoothness: coefficient of a spatial smoothness loss on the aircraft's and the
            adversary's policy means, ``smoothness * mean ||mu(o) - mu(o + smoothness_sigma *
            n)||^2`` (CAPS; :func:`cz150_marl.training.models.smoothness_penalty`); 0 (the
            paper) turns it off. smoothness_sigma: the observation noise of that loss, in the
            scaled observation's units.
        critic_observation: what the critics read: ``observation`` (their group's
            observation: the paper, SB3) or ``privileged``: the observation followed by the
            game's hidden variables (Delta_C, steady wind, gust, input delay;
            :meth:`cz150_marl.envs.core.GameCore.privileged`), an asymmetric actor-critic. Only
            training reads them; the actors, and so every exported policy, see the
            observation alone (docs/training.md, "Privileged critic").

    The defaults are the training recipe of this project (docs/learning.md); ``ppo=paper``
    (``conf/ppo/paper.yaml``: these defaults with ``gamma`` 0.99) is Table III with SB3's
    defaults.
    """

    lr: float = 3e-4
    adam_eps: float = 1e-5
    n_steps: int = 2048
    minibatch_size: int = 64
    n_epochs: int = 10
    gamma: float = 0.995
    gae_lambda: float = 0.95
    clip_epsilon: float = 0.2
    ent_coef: float = 0.0
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    normalize_advantage: bool = True
    separate_grad_clip: bool = False
    hidden: tuple[int, ...] = (64, 64)
    log_std_init: float = 0.0
    lr_schedule: str = "constant"
    smoothness: float = 0.0
    smoothness_sigma: float = 0.05
    critic_observation: str = "observation"


@dataclass(frozen=True)
class TrainConfig:
    """Schedule and runtime of a run.

    Attributes:
        mode: ``rarl`` (Algorithm 1), ``stochastic`` (aircraft only, stochastic Delta_C),
            ``adversary_vs_uic`` (an adversary trained against the fixed UIC baseline),
            ``adversary_vs_policy`` (an adversary trained against the frozen aircraft policy
            of ``opponents[0]``) or ``aircraft_vs_adversaries`` (the aircraft trained against
            the frozen adversaries of ``opponents``).
        n_iter: RARL iterations N_iter. n_envs: parallel envs.
        device: torch device. compile_env: compile the simulator step. compile_update: compile
            the PPO update step. compile_policy: compile the collector's policy
            (both actors' forward). save_every: keep a numbered checkpoint every this many
            iterations (``checkpoints/last.pt`` is rewritten after every phase).
        uic_controllers: path of the UIC controller set (``adversary_vs_uic``); empty = the
            shipped one.
        adversary_share: ``rarl`` and ``aircraft_vs_adversaries``: share of the envs in
            which the adversary acts while the aircraft collects its samples (the first
            round(share * n_envs) envs; the others draw Delta_C as the stochastic mode does).
            1.0 is Algorithm 1; below 1 the aircraft learns from a mixture of adversarial and
            stochastic uncertainty (docs/learning.md). The adversary's own phase always
            faces it everywhere.
        opponents: ``adversary_vs_policy`` and ``aircraft_vs_adversaries`` only: runs whose
            frozen policies play the group that does not learn, each a run directory (its
            final policy) or a checkpoint file (``.../checkpoints/iter_0200.pt``).
            ``adversary_vs_policy`` takes exactly one and plays its aircraft;
            ``aircraft_vs_adversaries`` plays the adversaries of all of them, each in an
            equal block of the adversary's envs (docs/training.md, "Training against
            frozen opponents"). Their observation layouts must be this run's.
        flight_computer: the named flight computer
            (:data:`~cz150_marl.envs.config.FLIGHT_COMPUTERS`) the run's policies are meant to be
            flown with, e.g. ``recommended`` for the robust recipe's stage 3: recorded only
            (training does not read it); evaluate.py warns when it flies such a run without
            it, and the export when its sidecar lacks it. Empty: the run's own env.
        mirror_policy: deliver the aircraft's policy mirror-averaged
            (:class:`~cz150_marl.training.models.MirrorPolicyNet`: the mean of its action and
            the mirror of its action in the mirrored situation), in ``policies/aircraft.pt``
            and so in evaluation and the ONNX export; checkpoints, warm starts and the
            learning curve keep the trained net itself (docs/training.md, "The
            mirror-averaged policy"). The robust recipe's stage 3 sets it.
        validation_adversary: a run directory or checkpoint whose frozen adversary also
            flies every learning-curve point's trials (the same seeds, adversarial
            uncertainty), logged as ``eval/adv_mpe``, ``eval/adv_maxpe``,
            ``eval/adv_failure_rate`` and added, scaled as the stochastic terms, to the
            ``select_best`` score. Meant for an adversary trained against another
            controller (``adversary_vs_policy``), never the evaluation adversary, whose
            trials it would then select on (docs/training.md, "Learning curve"). Empty: the
            learning curve is stochastic only.
        eval_every: every this many iterations (and at the end) fly the deterministic
            aircraft policy on ``eval_trials`` fixed trials (stochastic uncertainty, full
            disturbances, patterns cycled) and log ``eval/mpe``, ``eval/maxpe``,
            ``eval/failure_rate`` and ``eval/full_mpe`` (the learning curve); 0 turns it off.
        eval_trials: number of those trials (seeds ``EVAL_BASE_SEED + k``).
        select_best: keep the aircraft policy with the best learning-curve score,
            ``eval/mpe / 3 m + eval/maxpe / 8 m + eval/failure_rate / 2 %`` (each T1 target of
            docs/learning.md counts as 1), in ``checkpoints/best.pt``, and deliver it as the
            run's policy (``policies/<group>.pt``, checkpoint name ``final``) at the end; the
            learning-curve
            trials are then validation trials, disjoint from evaluation's seeds. False: the
            last iterate is the run's policy.
        disturbance_scale: multiplies the steady-wind speed range and the Dryden intensity
            w20 of the training envs only (1.0: they fly ``env.disturbances``). The validation
            trials of the learning curve and every evaluation fly ``env.disturbances``, so a
            scale above 1 trains for a margin beyond the weather the policy is judged in
            (docs/learning.md, section 4, "four candidates").
        uncertainty_scale: multiplies the Delta_C amplitude box (``aircraft.uncertainty.
            delta_min`` / ``delta_max``) of the training envs only, for the adversary and the
            stochastic process alike (1.0: they fly ``aircraft.uncertainty``; the rate bounds
            stay). The validation trials and every evaluation fly the unscaled box, so a scale
            above 1 trains against larger perturbations than the policy is judged under
            (docs/learning.md, section 5, "A larger Delta_C box in training").
        uncertainty_scale_from: the iteration from which the training envs fly the scaled
            box (0: from the start); before it they fly ``aircraft.uncertainty``. The envs are
            rebuilt once, at that iteration's start (episodes in flight are dropped).
        num_threads: torch intra-op threads (``torch.set_num_threads``); 0 keeps torch's
            default. 1 is fastest for the paper's small batches (8 envs, minibatch 64) and for
            parallel sweeps: several threads on tiny tensors spin and oversubscribe the cores
            (figures: docs/benchmarks.md).
        population: train this many runs that differ only in their seed (member m gets
            ``seed + 1000 * m``, so member 0 is the run ``population=1`` trains), side by side,
            and deliver the member whose best learning-curve score is lowest (needs
            ``select_best``; :mod:`cz150_marl.training.population`). 1: one run.
        population_workers: members trained at once, each in its own process with
            ``num_threads`` threads; 0: as many as there are members and cores this process
            may use (on SLURM: the job's ``cpus_per_task``).
        population_policy: what a population delivers: ``best`` (the member with the lowest
            best validation score) or ``ensemble`` (the mean action of every member's best
            iterate, :class:`cz150_marl.training.models.EnsemblePolicyNet`).
        init_from: warm start: a training checkpoint (``.pt``) or a run directory (its
            ``checkpoints/best.pt`` if there is one, else ``checkpoints/last.pt``) whose actor
            and critic weights initialise those of every group both runs have (the
            optimiser state, iteration and random streams start fresh). The networks'
            shapes must match (the same observation layout and ``ppo.hidden``). Read only
            when a run starts from scratch (not on resume). Empty: random initialisation
            (docs/learning.md, section 5, "Warm-started RARL").
    """

    mode: str = "rarl"
    n_iter: int = 100
    n_envs: int = 8
    device: str = "cpu"
    compile_env: bool = True
    compile_update: bool = True
    compile_policy: bool = True
    save_every: int = 10
    uic_controllers: str = ""
    num_threads: int = 1
    adversary_share: float = 1.0
    eval_every: int = 10
    eval_trials: int = 20
    select_best: bool = False
    disturbance_scale: float = 1.0
    uncertainty_scale: float = 1.0
    uncertainty_scale_from: int = 0
    population: int = 1
    population_workers: int = 0
    population_policy: str = "best"
    init_from: str = ""
    opponents: tuple[str, ...] = ()
    validation_adversary: str = ""
    flight_computer: str = ""
    mirror_policy: bool = False


@dataclass(frozen=True)
class LoggingConfig:
    """Outputs. csv: ``metrics.csv``. tensorboard: ``tb/`` event files. progress: tqdm bar."""

    csv: bool = True
    tensorboard: bool = True
    progress: bool = True


@dataclass(frozen=True)
class StageConfig:
    """One stage of a staged run (``stages``; :mod:`cz150_marl.training.stages`).

    Attributes:
        name: the stage's run directory, inside the staged run's.
        overrides: the Hydra overrides that compose the stage's config (``experiment=NAME``
            and any ``key=value``), applied before the command line's own; not
            ``train.n_iter``, ``train.init_from`` or ``stages``, which the staged run sets.
        share: the stage's share of the staged run's ``train.n_iter`` (the shares of all
            stages add up to 1; each stage gets at least one iteration).
        start: which weights of the stage before this one starts from: ``best`` (its run
            directory: ``checkpoints/best.pt``, or ``last.pt`` where it kept no best) or
            ``last`` (its last iterate, ``checkpoints/last.pt``). The first stage starts from
            the command line's ``train.init_from``, if any.
    """

    name: str = ""
    overrides: tuple[str, ...] = ()
    share: float = 0.0
    start: str = "best"


def override_key(override: str) -> str:
    """The config key a Hydra override names (``+a.b=1``, ``~a.b``, ``a.b=1``: ``a.b``)."""
    return override.split("=", 1)[0].lstrip("+~")


@dataclass(frozen=True)
class RunConfig:
    """Everything a run needs. ``resume``: continue from ``checkpoints/last.pt`` if present.
    ``stages``: a staged run, several runs in sequence, each starting from the last
    (:class:`StageConfig`; empty: one run).
    """

    aircraft: AircraftParams = field(default_factory=AircraftParams)
    env: EnvConfig = field(default_factory=EnvConfig)
    ppo: PPOConfig = field(default_factory=PPOConfig)
    train: TrainConfig = field(default_factory=TrainConfig)
    logging: LoggingConfig = field(default_factory=LoggingConfig)
    seed: int = 0
    resume: bool = True
    stages: tuple[StageConfig, ...] = ()

    def __post_init__(self) -> None:
        t, p = self.train, self.ppo
        self._check_stages()
        if t.mode not in TRAIN_MODES:
            raise ValueError(f"train.mode must be one of {sorted(TRAIN_MODES)}, got {t.mode!r}")
        for key, value in (("train.n_iter", t.n_iter), ("train.n_envs", t.n_envs),
                           ("train.save_every", t.save_every), ("ppo.n_steps", p.n_steps),
                           ("ppo.minibatch_size", p.minibatch_size),
                           ("ppo.n_epochs", p.n_epochs), ("train.population", t.population)):
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise ValueError(f"{key} must be a positive integer, got {value!r}")
        for key, value in (("train.eval_every", t.eval_every),
                           ("train.eval_trials", t.eval_trials),
                           ("train.population_workers", t.population_workers)):
            if not isinstance(value, int) or isinstance(value, bool) or value < 0:
                raise ValueError(f"{key} must be a non-negative integer, got {value!r}")
        if not 0.0 < t.adversary_share <= 1.0:
            raise ValueError(f"train.adversary_share must be in (0, 1], got {t.adversary_share!r}")
        if t.select_best and (t.eval_every < 1 or "aircraft" not in TRAIN_MODES[t.mode][1]):
            raise ValueError("train.select_best needs the learning curve (train.eval_every > 0) "
                             f"and a trained aircraft (not {t.mode})")
        fixed = TRAIN_MODES[t.mode][2]
        if fixed is not None and fixed[1] == "opponents":
            if not t.opponents:
                raise ValueError(f"train.mode={t.mode} needs train.opponents: the run(s) whose "
                                 f"frozen {fixed[0]} it trains against")
            if t.mode == "adversary_vs_policy" and len(t.opponents) != 1:
                raise ValueError("train.mode=adversary_vs_policy trains against one aircraft: "
                                 f"give one train.opponents entry, got {len(t.opponents)}")
        elif t.opponents:
            raise ValueError(f"train.opponents is read by the adversary_vs_policy and "
                             f"aircraft_vs_adversaries modes only, not {t.mode}")
        if t.validation_adversary and (t.eval_every < 1
                                       or "aircraft" not in TRAIN_MODES[t.mode][1]):
            raise ValueError("train.validation_adversary flies the learning-curve trials: it "
                             "needs train.eval_every > 0 and a trained aircraft")
        if t.flight_computer and t.flight_computer not in FLIGHT_COMPUTERS:
            raise ValueError(f"train.flight_computer must be empty or one of "
                             f"{sorted(FLIGHT_COMPUTERS)}, got {t.flight_computer!r}")
        if not isinstance(t.mirror_policy, bool):
            raise ValueError(f"train.mirror_policy must be true or false, got "
                             f"{t.mirror_policy!r}")
        if t.mirror_policy and "aircraft" not in TRAIN_MODES[t.mode][1]:
            raise ValueError(f"train.mirror_policy mirrors the aircraft's policy: "
                             f"train.mode={t.mode} trains none")
        if not all(isinstance(o, str) and o for o in t.opponents):
            raise ValueError(f"train.opponents must be non-empty paths, got {t.opponents!r}")
        if t.population_policy not in POPULATION_POLICIES:
            raise ValueError(f"train.population_policy must be one of {POPULATION_POLICIES}, "
                             f"got {t.population_policy!r}")
        if t.population > 1 and not t.select_best:
            raise ValueError("train.population > 1 chooses its member by the learning-curve "
                             "score: set train.select_best=true")
        if not (isinstance(t.disturbance_scale, (int, float)) and 0.0 < t.disturbance_scale
                and math.isfinite(t.disturbance_scale)):
            raise ValueError(f"train.disturbance_scale must be a positive number, "
                             f"got {t.disturbance_scale!r}")
        if not (isinstance(t.uncertainty_scale, (int, float))
                and not isinstance(t.uncertainty_scale, bool)
                and 0.0 < t.uncertainty_scale and math.isfinite(t.uncertainty_scale)):
            raise ValueError(f"train.uncertainty_scale must be a positive number, "
                             f"got {t.uncertainty_scale!r}")
        if not (isinstance(t.uncertainty_scale_from, int)
                and not isinstance(t.uncertainty_scale_from, bool)
                and t.uncertainty_scale_from >= 0):
            raise ValueError(f"train.uncertainty_scale_from must be an integer >= 0, "
                             f"got {t.uncertainty_scale_from!r}")
        if t.eval_every > 0 and t.eval_trials < 1:
            raise ValueError("train.eval_trials must be >= 1 when train.eval_every > 0")
        if not isinstance(t.num_threads, int) or t.num_threads < 0:
            raise ValueError(f"train.num_threads must be a non-negative integer, "
                             f"got {t.num_threads!r}")
        batch = t.n_envs * p.n_steps
        if p.minibatch_size > batch:
            raise ValueError(f"ppo.minibatch_size ({p.minibatch_size}) is larger than the batch "
                             f"train.n_envs * ppo.n_steps = {batch}")
        for key, value, lo, hi in (("ppo.lr", p.lr, 0.0, 1.0), ("ppo.gamma", p.gamma, 0.0, 1.0),
                                   ("ppo.gae_lambda", p.gae_lambda, 0.0, 1.0),
                                   ("ppo.clip_epsilon", p.clip_epsilon, 0.0, 1.0)):
            if not lo < value <= hi:
                raise ValueError(f"{key} must be in ({lo}, {hi}], got {value!r}")
        for key, value in (("ppo.ent_coef", p.ent_coef), ("ppo.vf_coef", p.vf_coef),
                           ("ppo.max_grad_norm", p.max_grad_norm), ("ppo.adam_eps", p.adam_eps),
                           ("ppo.smoothness", p.smoothness)):
            if value < 0:
                raise ValueError(f"{key} must be non-negative, got {value!r}")
        if not (p.smoothness_sigma > 0 and math.isfinite(p.smoothness_sigma)):
            raise ValueError(f"ppo.smoothness_sigma must be a positive number, "
                             f"got {p.smoothness_sigma!r}")
        if p.lr_schedule not in LR_SCHEDULES:
            raise ValueError(f"ppo.lr_schedule must be one of {LR_SCHEDULES}, got "
                             f"{p.lr_schedule!r}")
        if p.critic_observation not in CRITIC_OBSERVATIONS:
            raise ValueError(f"ppo.critic_observation must be one of {CRITIC_OBSERVATIONS}, "
                             f"got {p.critic_observation!r}")
        if not p.hidden or any(h < 1 for h in p.hidden):
            raise ValueError(f"ppo.hidden must be a non-empty list of positive widths, "
                             f"got {p.hidden!r}")
        want = TRAIN_MODES[t.mode][0]
        if self.env.uncertainty != want:
            raise ValueError(f"train.mode={t.mode} needs env.uncertainty={want}, got "
                             f"{self.env.uncertainty} (leave env.uncertainty unset)")

    def _check_stages(self) -> None:
        if not self.stages:
            return
        names = [s.name for s in self.stages]
        for i, s in enumerate(self.stages):
            if not s.name or s.name in (".", "..") or "/" in s.name or "\\" in s.name:
                raise ValueError(f"stages[{i}].name must be a directory name, got {s.name!r}")
            if not (s.share > 0 and math.isfinite(s.share)):
                raise ValueError(f"stages[{i}].share must be a positive number, got {s.share!r}")
            if s.start not in STAGE_STARTS:
                raise ValueError(f"stages[{i}].start must be one of {list(STAGE_STARTS)}, got "
                                 f"{s.start!r}")
            for o in s.overrides:
                if not isinstance(o, str):
                    raise ValueError(f"stages[{i}].overrides must be Hydra override strings, "
                                     f"got {o!r}")
                key = override_key(o)
                if key in STAGE_RESERVED_KEYS or key.startswith("stages."):
                    raise ValueError(f"stages[{i}].overrides may not set {key} (the staged "
                                     f"run sets it): {o!r}")
        if len(set(names)) != len(names):
            raise ValueError(f"stages: the names must differ, got {names}")
        total = sum(s.share for s in self.stages)
        if abs(total - 1.0) > 1e-6:
            raise ValueError(f"stages: the shares must add up to 1, got {total:g} "
                             f"({[s.share for s in self.stages]})")
        if self.train.n_iter < len(self.stages):
            raise ValueError(f"train.n_iter={self.train.n_iter} is too few for "
                             f"{len(self.stages)} stages (at least one iteration each)")
        its = self.stage_iterations
        if min(its) < 1:
            raise ValueError(f"train.n_iter={self.train.n_iter} gives a stage no iteration "
                             f"(shares {[s.share for s in self.stages]}: {list(its)})")

    @property
    def stage_iterations(self) -> tuple[int, ...]:
        """Each stage's iterations: ``train.n_iter`` split by the shares (cumulative rounding,
        so that they add up to ``train.n_iter``); empty for a run without stages.
        """
        n, acc, out, done = self.train.n_iter, 0.0, [], 0
        for s in self.stages:
            acc += s.share
            end = round(acc * n) if s is not self.stages[-1] else n
            out.append(end - done)
            done = end
        return tuple(out)

    @property
    def trained_groups(self) -> tuple[str, ...]:
        return TRAIN_MODES[self.train.mode][1]

    @property
    def fixed_opponent(self) -> tuple[str, str] | None:
        """(group that does not learn, ``uic`` or ``opponents``), or None (all groups learn)."""
        return TRAIN_MODES[self.train.mode][2]

    @property
    def train_env(self) -> EnvConfig:
        """The training envs' config: ``env`` with ``train.disturbance_scale`` applied."""
        k = self.train.disturbance_scale
        if k == 1.0:
            return self.env
        d = self.env.disturbances
        lo, hi = d.wind_speed
        return self.env.replace(disturbances=dataclasses.replace(
            d, wind_speed=(lo * k, hi * k), w20=d.w20 * k))

    @property
    def train_aircraft(self) -> AircraftParams:
        """The training envs' aircraft: ``aircraft`` with its Delta_C amplitude box multiplied
        by ``train.uncertainty_scale`` (the rate bounds unchanged), from iteration
        ``train.uncertainty_scale_from`` on (:meth:`train_aircraft_at`).
        """
        return self.train_aircraft_at(self.train.n_iter)

    def train_aircraft_at(self, iteration: int) -> AircraftParams:
        """The training envs' aircraft during iteration ``iteration`` (0-based): the scaled
        box from ``train.uncertainty_scale_from`` on, ``aircraft`` before it.
        """
        k = self.train.uncertainty_scale
        if k == 1.0 or iteration < self.train.uncertainty_scale_from:
            return self.aircraft
        return self.aircraft.replace(uncertainty=self.aircraft.uncertainty.scaled(k))

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def _build(cls: type, data: dict[str, Any] | None, key: str) -> Any:
    data = dict(data or {})
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = set(data) - names
    if unknown:
        raise ValueError(f"unknown key(s) in {key}: {sorted(unknown)}")
    data = {k: tuple(v) if isinstance(v, list) else v for k, v in data.items()}
    try:
        return cls(**data)
    except TypeError as exc:
        raise ValueError(f"invalid {key} config: {exc}") from exc


def _mapping(value: Any, key: str) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise ValueError(f"{key} must be a mapping (name, overrides, share, start), got "
                         f"{value!r}")
    return value


def run_config_from_dict(data: dict[str, Any]) -> RunConfig:
    """Build a :class:`RunConfig` from a plain dict (e.g. ``OmegaConf.to_container(cfg)``).

    ``env.uncertainty`` follows ``train.mode`` unless given explicitly. Keys that are not part of
    the schema (``name``, ``experiment``, ``hydra``) are ignored.
    """
    data = dict(data)
    train = _build(TrainConfig, data.get("train"), "train")
    env = dict(data.get("env") or {})
    env.setdefault("uncertainty", TRAIN_MODES.get(train.mode, ("adversarial",))[0])
    if env.get("uncertainty") is None:
        env["uncertainty"] = TRAIN_MODES.get(train.mode, ("adversarial",))[0]
    return RunConfig(
        aircraft=aircraft_from_dict({k: v for k, v in (data.get("aircraft") or {}).items()
                                     if k != "name"}),
        env=env_config_from_dict(env),
        ppo=_build(PPOConfig, data.get("ppo"), "ppo"),
        train=train,
        logging=_build(LoggingConfig, data.get("logging"), "logging"),
        seed=int(data.get("seed", 0)),
        resume=bool(data.get("resume", True)),
        stages=tuple(_build(StageConfig, _mapping(s, f"stages[{i}]"), f"stages[{i}]")
                     for i, s in enumerate(data.get("stages") or ())),
    )
