# vpdrake's SAC on the seed's run 17 (same mesh, pose, continuous x-y box, 60 deg tilt, 20 views), with
# ours-run18-sac's settings: an off-policy learner that replays every rendered view, the entropy
# weight starting at 0.01, a short horizon (gamma 0.5: each step favours its own gain given what is
# covered, the greedy rule for a submodular objective), 64 coverage regions in the observation and
# one gradient step per rendered view; and view t's training reward grown by 1.25^t, so the last
# views' gains (a thousandth of the area) stay above the critic's error and the policy keeps
# spreading them. (gamma 0.8, 16 regions and half an update per view plateaued at 0.216-0.221 from
# 50,000 to 84,000 steps; without the growth these settings stayed near 0.21 from 14,000 steps on.)
name: ours-run17-sac
extends: seed-run17
description: Run 17's continuous x-y box and budget with SAC, two environments, 64 coverage regions
algorithm: sac
n_envs: 2
regions: 64
checkpoint_every: 2000   # each checkpoint is a candidate for best_model.zip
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
