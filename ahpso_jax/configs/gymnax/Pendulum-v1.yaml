# gymnax/Pendulum-v1: Rejax's PPO setting (github.com/keraJLi/rejax, configs/gymnax/pendulum.yaml,
# commit d751095): 100 envs x 100 steps, 10 epochs of 10 minibatches, lr 1e-3, gamma 0.995, no entropy
# bonus, 2 x 64 swish towers, observations normalised, clipped value loss.
# Two changes from it, measured (2 seeds, 2026-12-16): at Rejax's 150k steps and constant lr this trainer
# ends near -1,000 (-885, -783); at 1M steps with the lr constant near -350 (-422, -296: the return
# reaches about -200 by 500k and falls again); at 1M with the lr annealed to 0, -126 and -103. So:
# - total_timesteps 1M, not 150k; the lr annealed linearly (Rejax: constant).
# Where this trainer differs from Rejax's PPO otherwise (it cannot be set here):
# - one Adam over actor and critic with global-norm clipping at max_grad_norm (Rejax: an Adam each,
#   element-wise clipping at max_grad_norm, actor then critic on each minibatch);
# - the Gaussian's mean is tanh-squashed to the action bounds (Rejax: a linear mean, the sample clipped);
# - orthogonal init (Rejax: Flax's lecun-normal);
# - GAE bootstraps V(s') on truncation, which is the only way a Pendulum episode ends (Rejax: terminal);
# - observation statistics updated once an iteration, after the update (Rejax: every step of the rollout).
total_timesteps: 1000000
ppo:
  num_envs: 100
  num_steps: 100
  update_epochs: 10
  num_minibatches: 10
  lr: 1.0e-3
  anneal_lr: true
  max_grad_norm: 10.0
  gamma: 0.995
  gae_lambda: 0.95
  clip_eps: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  clip_value: true
  normalize_obs: true
network:
  actor_hidden: [64, 64]
  critic_hidden: [64, 64]
  activation: swish
