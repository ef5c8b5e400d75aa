# A seed-paper run as published (seed_results.csv); mesh path relative to the repository root.
name: seed-run14
description: 'The seed paper''s run 14: ppo, continuous x-y box (z fixed), 3 poses
  per episode'
algorithm: ppo
env: continuous
free:
- x
- y
fixed:
  pitch: 270.0
workpiece: ../shared/reference/workpieces/workpiece_1.STL
pose_xyzrpy:
- 1.9
- -0.2
- 1.06
- 0.0
- 0.0
- 3.141592653589793
candidates: {}
budget: 3
episodes: 33243
reward: total_area
occlusion_width: 256
hyperparameters:
  learning_rate: 0.0001
  batch_size: 4
  n_steps: 64
  gamma: 0.7
  clip_range: 0.2
  ent_coef: 0.1
  vf_coef: 0.5
  net_arch:
  - 64
  - 64
seed_result:
  final_mean_coverage: 0.043
  best_coverage: 0.078
