# vpdrake's own DQN settings on the seed's run 16 (same mesh, pose, 144-view grid, 10 views, same steps).
# The seed's settings keep SB3's target update every 10,000 steps: two updates in a 21k-step run, so
# Q barely moves. Here: a target update every 250 steps, an update every step, a larger learning rate
# and batch, undiscounted returns over the fixed 10-view episode, and a longer exploration phase.
name: ours-run16-dqn
extends: seed-run16
description: Run 16's action space, budget and training length with DQN settings that learn
algorithm: dqn
hyperparameters:
  learning_rate: 0.0005
  gamma: 1.0
  batch_size: 64
  train_freq: 1
  target_update_interval: 250
  learning_starts: 500
  exploration_initial_eps: 1.0
  exploration_final_eps: 0.02
  exploration_fraction: 0.4
  net_arch: [128, 128]
