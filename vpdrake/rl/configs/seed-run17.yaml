# A seed-paper run as published (seed_results.csv); mesh path relative to the repository root.
name: seed-run17
description: 'The seed paper''s run 17: ppo, continuous (60 deg tilt), 20 poses per
  episode'
algorithm: ppo
env: continuous
free:
- x
- y
# The seed gives only the 60 deg tilt, not its direction or the height. At the box's default height
# (part centre + 0.388 m) the tilted N35's 0.312-0.464 m range ends above the part and nothing is seen;
# z puts the part's top face at mid-range along the tilted axis (1.119 + 0.388 cos 60 deg). Pitch 330
# points the optical axis 60 deg from vertical towards +x, away from the robot base (x 0.5), so the arm
# stays on its side of what the sensor sees: of an 8 x 8 grid 45 views are reachable and 39 see the part
# (greedy, 20 views: 0.230). Pitch 210 looks back towards the robot, where the reachable views look past
# the part (4 of 64 see it, 0.058); yaw 90 or 270 lie between (0.05-0.16).
fixed:
  pitch: 330.0
  z: 1.31
workpiece: ../shared/reference/workpieces/workpiece_1.STL
pose_xyzrpy:
- 1.9
- -0.2
- 1.06
- 0.0
- 0.0
- 3.141592653589793
candidates: {}
budget: 20
episodes: 13033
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
  final_mean_coverage: 0.307
  best_coverage: 0.407
