# vpdrake's own settings on the seed's run 16 (same mesh, pose, 144-view grid and 10-view budget).
name: ours-run16-maskableppo
extends: seed-run16
description: Run 16's action space and budget with MaskablePPO, coverage in the state and masked repeats
algorithm: maskable_ppo
reward: inspectable
episodes: 3000
hyperparameters:
  learning_rate: 0.0003
  gamma: 0.99
  n_steps: 512
  batch_size: 128
  ent_coef: 0.01
  net_arch: [128, 128]
