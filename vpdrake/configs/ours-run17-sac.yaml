# vpdrake's SAC on the seed's run 17 (same mesh, pose, continuous x-y box, 60 deg tilt, 20 views), with
# ours-run15-sac's settings (an off-policy learner that replays every rendered view, the entropy weight
# starting at 0.01) but discounted: with 20 views and undiscounted returns the remaining episode's
# value swamps a view's own gain, the actor's mean stops depending on the state and the deterministic
# policy stacks its views in one place while its noise does the spreading. gamma 0.8 makes each step
# favour its own gain given what is covered (coverage is submodular: that is the greedy planner's rule).
name: ours-run17-sac
extends: seed-run17
description: Run 17's continuous x-y box and budget with SAC, two environments
algorithm: sac
n_envs: 2
checkpoint_every: 2000   # each checkpoint is a candidate for best_model.zip
hyperparameters:
  learning_rate: 0.0003
  gamma: 0.8
  batch_size: 256
  learning_starts: 1000
  ent_coef: auto_0.01
  net_arch: [128, 128]
