# A seed-paper run as published (seed_results.csv); mesh path relative to the repository root.
name: seed-run10
description: 'The seed paper''s run 10: dqn, square grid (15 = 3x5), 3 poses per episode'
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
  set: seed-square
  step_x: 0.3
  step_y: 0.21
  eps: 0.09
  yaws_deg:
  - 45.0
budget: 3
episodes: 5040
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
  final_mean_coverage: 0.101
  best_coverage: 0.107
