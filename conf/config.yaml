# cz150-marl training run. `python train.py` trains the robust recipe (recipe/rarl.yaml): RARL
# at T2's budget of 500 iterations in three stages, 50 stochastic + 350 RARL + 100 RARL with the
# integrating trim (docs/learning.md, section 3). Every other train mode (train=stochastic,
# train=adversary_vs_uic, ...) and every experiment preset but robust_staged trains one run;
# recipe=single makes RARL one run too (N_iter = 100, the dataclass defaults).
# experiment=paper gives the paper's exact setting (Table III, 27-channel observation).
# Every default is a dataclass default (cz150_marl.training.config.RunConfig and the configs it
# holds), stored by cz150_marl.config_store; the groups below set only what differs.
# `python train.py --cfg job` prints the composed config.
defaults:
  - aircraft: cz150
  - env: default
  - train: rarl
  - ppo: default
  - logging: default
  - base_config     # seed, resume (RunConfig); before experiment, so that a preset can set them
  - recipe: ${train}  # what the train mode trains: recipe/rarl.yaml three stages, the others one run
  - experiment: null
  - override hydra/job_logging: default
  - _self_

# seed (0): network init, sampling and (via seed * 1000003 + ...) the env streams;
# resume (true): continue from <run dir>/checkpoints/last.pt when it exists
name: ${train.mode}

hydra:
  run:
    # Deterministic run directory: rerunning the same command resumes the same run.
    dir: outputs/${name}/${hydra:job.override_dirname}
  sweep:
    dir: multirun/${name}
    subdir: ${hydra:job.override_dirname}
  job:
    chdir: false
    config:
      override_dirname:
        exclude_keys: [resume, logging.progress, logging.tensorboard, hydra.launcher.n_jobs,
                       train.device, train.compile_env, train.compile_update,
                       train.compile_policy, train.num_threads, train.population_workers]
