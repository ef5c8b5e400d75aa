# vpdrake's SAC on the seed's run 18 (same mesh, pose, continuous x-y box, straight down, 30 views).
# An off-policy learner that replays every rendered view, the entropy weight starting at 0.01, and:
# - discounted (gamma 0.5): with 30 views and undiscounted returns the remaining episode's value
#   swamps a view's own gain, the actor's mean stops depending on the state and the deterministic
#   policy stacks its views in one place while its noise does the spreading. A short horizon makes
#   each step favour its own gain given what is covered (coverage is submodular: the greedy rule);
# - 64 coverage regions in the observation (16 are coarser than a view's footprint: after ten views
#   every region is partly covered and the state no longer says where the holes are);
# - two gradient steps per two-environment step (one update per rendered view, SB3's default is half);
# - the regions drawn over what the 16 x 16 grid's reachable views see (46 % of the inspectable area:
#   a region then reads 1 when done), each region's share of that area still uncovered observed too, and
#   a view rewarded with its share of it (late views' rewards as large as the first's).
#   At SB3's target entropy 0.438 at 25,000 steps (97 % of the grid greedy), 0.41-0.42 from 30,000
#   to 40,000; without the last two, 0.41 from 32,500 on;
# - the target entropy -4, not SB3's -2 (minus the action dimension): the policy's noise per component
#   shrinks about e-fold, so the critic values the view aimed at rather than a blur over its
#   neighbours. 0.446 at 40,000 steps (98.5 %), 0.435-0.446 from 40,000 to 50,000.
name: ours-run18-sac
extends: seed-run18
description: Run 18's continuous x-y box and budget with SAC, two environments, 64 coverage regions
algorithm: sac
n_envs: 2
regions: 64
seeable_regions: true
relative_reward: true
observe_left: true
checkpoint_every: 1000   # each checkpoint is a candidate for best_model.zip
hyperparameters:
  learning_rate: 0.0003
  gamma: 0.5
  batch_size: 256
  learning_starts: 1000
  gradient_steps: 2
  ent_coef: auto_0.01
  net_arch: [128, 128]
  target_entropy: -4.0
