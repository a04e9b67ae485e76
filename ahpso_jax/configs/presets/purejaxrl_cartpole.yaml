# PureJaxRL's CartPole-v1 PPO (purejaxrl/ppo.py's __main__ config), for same-work comparisons:
# separate 2 x 64 tanh actor and critic towers, orthogonal init, one Adam (eps 1e-5) with
# global-norm clipping over both, lr annealed linearly, advantages normalised per minibatch,
# PureJaxRL's clipped value loss with its 1/2 factor.
# The one difference left: our GAE bootstraps V(s') on truncation (500 steps), PureJaxRL's
# treats every `done` as terminal. Random streams differ, so runs are not step-for-step equal.
#   python -m ahpso_jax.train preset=purejaxrl_cartpole
env: cartpole
algo: ppo
total_timesteps: 500000
ppo:
  num_envs: 4
  num_steps: 128
  update_epochs: 4
  num_minibatches: 4
  gamma: 0.99
  gae_lambda: 0.95
  clip_eps: 0.2
  ent_coef: 0.01
  vf_coef: 0.5
  max_grad_norm: 0.5
  lr: 2.5e-4
  anneal_lr: true
  clip_value: true
network:
  actor_hidden: [64, 64]
  critic_hidden: [64, 64]
