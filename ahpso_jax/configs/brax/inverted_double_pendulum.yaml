# brax/inverted_double_pendulum: Brax's PPO setting for this task (github.com/google/brax,
# notebooks/training.ipynb, commit 0b96d05): 2048 envs, 32 minibatches of 1024 x 5-step unrolls
# (163,840 steps an update), 4 epochs, lr 3e-4, discount 0.97, entropy cost 1e-2, observations
# normalised, 20M steps. Swish towers as Brax's default networks.
# Where this trainer differs from Brax's PPO (it cannot be set here):
# - an update's 163,840 steps are 80 steps of each env, one GAE over the 80 (Brax: 16 unrolls
#   of 5 steps, each bootstrapped from V after its 5th step);
# - networks 2 x 64 for actor and critic (Brax: policy 4 x 32, value 5 x 256), the Gaussian's mean
#   tanh-squashed (Brax: a tanh-transformed Normal);
# - no reward scaling (Brax: x10); max_grad_norm 1e9 leaves the gradients unclipped, as Brax's default;
# - our episode limit of 1000 steps is Brax's episode_length; GAE bootstraps on truncation as Brax's.
total_timesteps: 20000000
ppo:
  num_envs: 2048
  num_steps: 80
  update_epochs: 4
  num_minibatches: 32
  lr: 3.0e-4
  anneal_lr: false
  gamma: 0.97
  gae_lambda: 0.95
  clip_eps: 0.3
  ent_coef: 0.01
  vf_coef: 0.5
  max_grad_norm: 1.0e9
  normalize_obs: true
network:
  actor_hidden: [64, 64]
  critic_hidden: [64, 64]
  activation: swish
