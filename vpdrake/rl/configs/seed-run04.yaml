# A seed-paper run as published (seed_results.csv); mesh path relative to the repository root.
name: seed-run04
description: 'The seed paper''s run 04: qlearning, square grid (24), 5 poses per episode'
algorithm: qlearning
workpiece: ../shared/reference/workpieces/abc_mesh_1_scale_4.STL
pose_xyzrpy:
- 1.3
- -1.1
- 1.13
- 0.0
- 0.0
- 0.0
candidates:
  set: seed-square
  step_x: 0.22
  step_y: 0.21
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
  final_mean_coverage: 0.171
  best_coverage: 0.213
