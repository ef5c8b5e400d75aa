# vpdrake's SAC on the seed's run 17 (same mesh, pose, continuous x-y box, 60 deg tilt, 20 views), with
# ours-run15-sac's settings: an off-policy learner that replays every rendered view, undiscounted
# 20-view returns, the entropy weight starting at 0.01 (gains are hundredths of the area per view).
name: ours-run17-sac
extends: seed-run17
description: Run 17's continuous x-y box and budget with SAC, two environments
algorithm: sac
n_envs: 2
hyperparameters:
  learning_rate: 0.0003
  gamma: 1.0
  batch_size: 256
  learning_starts: 1000
  ent_coef: auto_0.01
  net_arch: [128, 128]
