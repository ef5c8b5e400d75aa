# vpdrake's own settings.
name: ours-bracket-dqn
description: The bracket with the seed's triangular grid and a masked DQN
algorithm: dqn
workpiece: bracket
pose_xyzrpy: null
candidates:
  set: seed-triangle
  step_x: 0.1
  step_y: 0.1
  eps: 0.05
budget: 8
episodes: 2500
reward: inspectable
hyperparameters:
  learning_rate: 0.0005
  gamma: 0.99
  exploration_initial_eps: 1.0
  exploration_final_eps: 0.02
  exploration_fraction: 0.3
  net_arch:
  - 128
  - 128
