# cartpole (gymnax CartPole-v1). Tuned for wall-clock on a 2-core CPU:
# 8 of 8 seeds reach a deterministic return of 500 at 150k steps
# (`python -m ahpso_jax.train env=cartpole num_seeds=8`).
total_timesteps: 150000
ppo:
  num_envs: 16
  num_steps: 32
  lr: 1.0e-3
