# vpdrake's own PPO settings on the seed's run 14 (same mesh, pose, continuous x-y box, 3 views).
# The seed's batch of 4 and n_steps of 64 give very noisy updates and gamma 0.7 discounts the last
# views' gain; here: longer rollouts on two environments, batches of 64, undiscounted 3-view returns.
name: ours-run14-ppo
extends: seed-run14
description: Run 14's continuous x-y box and budget with PPO settings that learn, two environments
n_envs: 2
hyperparameters:
  learning_rate: 0.0003
  gamma: 1.0
  n_steps: 192
  batch_size: 64
  n_epochs: 10
  ent_coef: 0.0
  net_arch: [64, 64]
