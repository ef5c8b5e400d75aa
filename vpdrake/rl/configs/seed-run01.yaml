# A seed-paper run as published (seed_results.csv); mesh path relative to the repository root.
name: seed-run01
description: 'The seed paper''s run 01: qlearning, square grid (24 positions x 1 orientation),
  5 poses per episode'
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
  set: seed-square
  step_x: 0.2
  step_y: 0.17
  eps: 0.09
  yaws_deg:
  - 45.0
budget: 5
episodes: 2500
reward: total_area
hyperparameters:
  alpha: 0.1
  gamma: 0.7
  epsilon: 0.9
  epsilon_decay: 0.999
seed_result:
  final_mean_coverage: 0.131
  best_coverage: 0.167
