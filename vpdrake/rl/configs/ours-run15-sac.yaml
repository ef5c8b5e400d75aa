# vpdrake's SAC on the seed's run 15 (same mesh, pose, continuous x-y box, 5 views).
# PPO plateaus near 95 % of the grid greedy here: each episode is a 10-number search with a sparse,
# deterministic payoff, where an off-policy learner that replays every rendered view needs far fewer
# (slow, rendered) steps. Undiscounted 5-view returns; the replay buffer is checkpointed for --resume.
# Gains are a few hundredths of the area per view: SAC's default entropy weight (starting at 1) would
# outweigh them for thousands of steps, so it starts at 0.01 (still tuned automatically).
name: ours-run15-sac
extends: seed-run15
description: Run 15's continuous x-y box and budget with SAC, two environments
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
