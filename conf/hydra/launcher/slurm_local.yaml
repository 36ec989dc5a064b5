# submitit's local executor: runs the SLURM code path on this machine (used by the tests).
defaults:
  - submitit_local
timeout_min: 60
cpus_per_task: 1
nodes: 1
