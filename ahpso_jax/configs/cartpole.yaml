# cartpole (gymnax CartPole-v1). Tuned for wall-clock on a 2-core CPU:
# 8 of 8 seeds reach a deterministic return of 500 at 150k steps
# (`python -m ahpso_jax.train env=cartpole num_seeds=8`).
total_timesteps: 150000
ppo:
  num_envs: 16
  num_steps: 32
  lr: 1.0e-3
# DDPG on a discrete task: epsilon-random actions, with the pendulum's learning rates and tau.
# Chosen on gymnax cartpole, seeds 100-107, 150k steps, by the highest mean final return
# (experiments/tune_ddpg_cartpole.py; results/tune_ddpg_cartpole.md). The 8 settings' means
# (263-377) lie within DDPG's seed spread here: 8 seeds cannot rank them.
ddpg:
  random_action_prob: 0.2
