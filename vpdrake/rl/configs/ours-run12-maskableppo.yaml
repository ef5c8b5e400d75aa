# vpdrake's own settings on the seed's run 12 (same mesh, pose, action set, 3-view budget).
name: ours-run12-maskableppo
extends: seed-run12
description: Run 12's action space and budget with MaskablePPO, masked repeats and coverage in the state
algorithm: maskable_ppo
hyperparameters:
  learning_rate: 0.0003
  gamma: 1.0
  n_steps: 240
  batch_size: 60
  ent_coef: 0.01
  net_arch: [64, 64]
