# vpdrake's SAC on the seed's run 17 (same mesh, pose, continuous x-y box, 60 deg tilt, 20 views), with
# ours-run18-sac's settings: an off-policy learner that replays every rendered view, the entropy
# weight starting at 0.01, a short horizon (gamma 0.5: each step favours its own gain given what is
# covered, the greedy rule for a submodular objective), one gradient step per rendered view, 64
# coverage regions drawn over what the 16 x 16 grid's reachable views see (25 % of the inspectable
# area), each region's share of that area still uncovered in the observation, and a view's reward its
# share of it. The target entropy is -4, not SB3's -2 (minus the action dimension): the policy's noise
# per component shrinks about e-fold, so the critic values the view aimed at rather than a blur over
# the neighbouring grid cells, which is what the last views' small holes need. 0.228 at 35,000 steps
# (97 % of the grid greedy), 0.223-0.228 from 14,000 on; at -2 0.220 at 18,000 (93 %), 0.210-0.220 to
# 40,000. (128 regions at -2: 0.223 at 34,000, 0.205-0.223 from 17,000.)
name: ours-run17-sac
extends: seed-run17
description: Run 17's continuous x-y box and budget with SAC, two environments, 64 coverage regions
algorithm: sac
n_envs: 2
regions: 64
checkpoint_every: 1000   # each checkpoint is a candidate for best_model.zip
seeable_regions: true
relative_reward: true
observe_left: true
hyperparameters:
  learning_rate: 0.0003
  gamma: 0.5
  batch_size: 256
  learning_starts: 1000
  gradient_steps: 2
  ent_coef: auto_0.01
  net_arch: [128, 128]
  target_entropy: -4.0
