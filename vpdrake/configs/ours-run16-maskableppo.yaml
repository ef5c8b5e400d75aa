# vpdrake's own settings.
name: ours-run16-maskableppo
description: Run 16's action space and budget with MaskablePPO, coverage in the state
  and masked repeats
algorithm: maskable_ppo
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
episodes: 3000
reward: inspectable
hyperparameters:
  learning_rate: 0.0003
  gamma: 0.99
  n_steps: 512
  batch_size: 128
  ent_coef: 0.01
  net_arch:
  - 128
  - 128
