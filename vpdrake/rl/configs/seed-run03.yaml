# A seed-paper run as published (seed_results.csv); mesh path relative to the repository root.
name: seed-run03
description: 'The seed paper''s run 03: qlearning, 30 sampled poses, 5 poses per episode'
algorithm: qlearning
workpiece: ../shared/reference/workpieces/workpiece_1.STL
pose_xyzrpy:
- 1.9
- -0.2
- 1.06
- 0.0
- 0.0
- 3.141592653589793
candidates:
  set: seed-random
  n: 30
budget: 5
episodes: 2500
reward: total_area
hyperparameters:
  alpha: 0.1
  gamma: 0.7
  epsilon: 0.9
  epsilon_decay: 0.999
seed_result:
  final_mean_coverage: 0.119
  best_coverage: 0.254
