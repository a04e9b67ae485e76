# inverted_pendulum (MJX). Many short rollouts: MJX steps are cheap in a wide
# batch and expensive one after another.
total_timesteps: 300000
ppo:
  num_envs: 64
  num_steps: 32
  lr: 3.0e-3
