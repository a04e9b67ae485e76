# gymnax/Acrobot-v1: Rejax's PPO setting (github.com/keraJLi/rejax, configs/gymnax/acrobot.yaml,
# commit d751095): 5 envs x 100 steps, 5 epochs of 5 minibatches, lr 7.5e-4 (constant), 100k steps,
# 2 x 64 tanh towers, observations normalised, PureJaxRL-style clipped value loss.
# Where this trainer differs from Rejax's PPO (it cannot be set here):
# - one Adam over actor and critic with global-norm clipping at max_grad_norm (Rejax: an Adam each,
#   element-wise clipping at max_grad_norm, actor then critic on each minibatch);
# - orthogonal init (Rejax: Flax's lecun-normal);
# - GAE bootstraps V(s') on truncation (Rejax: every done is terminal);
# - observation statistics updated once an iteration, after the update (Rejax: every step of the rollout).
total_timesteps: 100000
ppo:
  num_envs: 5
  num_steps: 100
  update_epochs: 5
  num_minibatches: 5
  lr: 7.5e-4
  anneal_lr: false
  max_grad_norm: 0.5
  gamma: 0.99
  gae_lambda: 0.95
  clip_eps: 0.2
  ent_coef: 0.01
  vf_coef: 0.5
  clip_value: true
  normalize_obs: true
network:
  actor_hidden: [64, 64]
  critic_hidden: [64, 64]
  activation: tanh
