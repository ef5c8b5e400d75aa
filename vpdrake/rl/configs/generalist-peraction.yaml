# A generalist with a per-action head: one small MLP scores every action from its own direction,
# availability and unmeasured facing area plus a context. Build its data first:
#   vpdrake dataset build --parts 64 --seed 0 --out runs/generalist-data
# then `vpdrake train generalist-peraction` (docs/generalist.md: wall time, figures).
name: generalist-peraction
planner: generalist
description: As generalist-small with one action scorer shared by all actions (PerActionHead)
dataset: runs/generalist-data
dataset_parts: 64
dataset_seed: 0
budgets: [5, 10, 20]
steps: 100000
n_envs: 8
seed: 0
checkpoint_every: 10000
cnn_channels: [32, 64]
features_dim: 128
head: per_action
net_arch: [256]
hyperparameters:
  learning_rate: 0.0003
  n_steps: 64
  batch_size: 128
  n_epochs: 4
  gamma: 0.99
  ent_coef: 0.01
