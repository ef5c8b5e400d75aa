# A seed-paper run as published (seed_results.csv); mesh path relative to the repository root.
name: seed-run16
description: 'The seed paper''s run 16: dqn, triangular grid (144 = 36 x 4 tilts),
  10 poses per episode'
algorithm: dqn
workpiece: ../shared/reference/workpieces/workpiece_1.STL
pose_xyzrpy:
- 1.9
- -0.2
- 1.06
- 0.0
- 0.0
- 3.141592653589793
candidates:
  set: seed-triangle
  step_x: 0.135
  step_y: 0.17
  eps: 0.09
budget: 10
episodes: 2131
reward: total_area
hyperparameters:
  learning_rate: 0.0001
  gamma: 0.99
  exploration_initial_eps: 0.9
  exploration_final_eps: 0.05
  exploration_fraction: 0.2
  net_arch:
  - 64
  - 64
seed_result:
  final_mean_coverage: 0.389
  best_coverage: 0.58
