# The first generalist (shipped until 2026-12-17; generalist-dagger replaced it): MaskablePPO with a voxel 3D CNN over
# 64 generated parts. Build its data first:
#   vpdrake dataset build --parts 64 --seed 0 --out runs/generalist-data
# then `vpdrake train generalist-small` (docs/generalist.md: wall time, figures).
name: generalist-small
planner: generalist
description: One policy for unseen parts; 128 directions x 2 stand-offs, budgets 5/10/20
dataset: runs/generalist-data
dataset_parts: 64
dataset_seed: 0
budgets: [5, 10, 20]
steps: 200000
n_envs: 8
seed: 0
checkpoint_every: 10000
cnn_channels: [32, 64]
features_dim: 256
net_arch: [256]
hyperparameters:
  learning_rate: 0.0003
  n_steps: 64
  batch_size: 128
  n_epochs: 4
  gamma: 0.99
  ent_coef: 0.01
