# The shipped generalist (vpdrake/rl/models/generalist.zip): the per-action head, started by DAgger from
# greedy on the 64 generated parts' rendered matrices, then MaskablePPO on the reward. Build its data first:
#   vpdrake dataset build --parts 64 --seed 0 --out runs/generalist-data
# then `vpdrake train generalist-dagger` (docs/generalist.md: wall time, figures).
name: generalist-dagger
planner: generalist
description: Per-action head over the unoccluded estimate, DAgger from greedy, then MaskablePPO
dataset: runs/generalist-data
dataset_parts: 64
dataset_seed: 0
budgets: [5, 10, 20]
steps: 20000
n_envs: 8
seed: 0
checkpoint_every: 10000
cnn_channels: [32, 64]
features_dim: 128
head: per_action
net_arch: [256]
imitation_rounds: 4
imitation_epochs: 16
hyperparameters:
  learning_rate: 0.0001
  n_steps: 64
  batch_size: 128
  n_epochs: 4
  gamma: 0.99
  ent_coef: 0.0
