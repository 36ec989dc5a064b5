# SLURM sweeps via submitit: python train.py -m hydra/launcher=slurm seed=0,1,2,3
defaults:
  - submitit_slurm
timeout_min: 360
cpus_per_task: 4
mem_gb: 8
nodes: 1
tasks_per_node: 1
partition: null     # set to your cluster's partition, e.g. hydra.launcher.partition=normal_q
account: null
array_parallelism: 64
