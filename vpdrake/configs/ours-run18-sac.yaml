# vpdrake's SAC on the seed's run 18 (same mesh, pose, continuous x-y box, straight down, 30 views), with
# ours-run15-sac's settings: an off-policy learner that replays every rendered view, undiscounted
# 30-view returns, the entropy weight starting at 0.01 (gains are hundredths of the area per view).
name: ours-run18-sac
extends: seed-run18
description: Run 18's continuous x-y box and budget with SAC, two environments
algorithm: sac
n_envs: 2
hyperparameters:
  learning_rate: 0.0003
  gamma: 1.0
  batch_size: 256
  learning_starts: 1000
  ent_coef: auto_0.01
  net_arch: [128, 128]
