# gymnax/MountainCarContinuous-v0: Rejax's PPO setting (github.com/keraJLi/rejax,
# configs/gymnax/continuous_mountaincar.yaml, commit d751095): 5 envs x 100 steps, 10 epochs of
# 10 minibatches, lr 3e-4 (constant), 200k steps, gamma 0.9, no entropy bonus, 2 x 64 relu towers,
# no observation normalisation, clipped value loss.
# Where this trainer differs from Rejax's PPO (it cannot be set here):
# - one Adam over actor and critic with global-norm clipping at max_grad_norm (Rejax: an Adam each,
#   element-wise clipping at max_grad_norm, actor then critic on each minibatch);
# - the Gaussian's mean is tanh-squashed to the action bounds (Rejax: a linear mean, the sample clipped);
# - orthogonal init (Rejax: Flax's lecun-normal);
# - GAE bootstraps V(s') on truncation (Rejax: every done is terminal).
total_timesteps: 200000
ppo:
  num_envs: 5
  num_steps: 100
  update_epochs: 10
  num_minibatches: 10
  lr: 3.0e-4
  anneal_lr: false
  max_grad_norm: 10.0
  gamma: 0.9
  gae_lambda: 0.95
  clip_eps: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  clip_value: true
network:
  actor_hidden: [64, 64]
  critic_hidden: [64, 64]
  activation: relu
