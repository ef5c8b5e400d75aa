# vpdrake's SAC on the seed's run 14 (same mesh, pose, continuous x-y box, 3 views), with
# ours-run15-sac's settings: off-policy (every rendered view replayed), undiscounted 3-view returns,
# the entropy weight starting at 0.01 (gains are hundredths of the area per view).
name: ours-run14-sac
extends: seed-run14
description: Run 14's continuous x-y box and budget with SAC, two environments
algorithm: sac
n_envs: 2
checkpoint_every: 2000   # each checkpoint is a candidate for best_model.zip
hyperparameters:
  learning_rate: 0.0003
  gamma: 1.0
  batch_size: 256
  learning_starts: 1000
  ent_coef: auto_0.01
  net_arch: [128, 128]
