"""The learning algorithms, as pure JAX functions of explicit state.

- `networks`: the Flax actor (categorical / tanh-mean Gaussian) and critic;
- `evaluation`: batches of episodes that stop once all have ended (final
  evaluation, the swarm's fitness, the critic's data);
- `ppo`: rollout, GAE, the clipped loss (eq 4, 5), one iteration;
- `hybrid`: an AHPSO-PPO cycle, PPO iterations then a swarm phase (section 4);
- `ddpg`: the DDPG baseline.

The swarm itself is `ahpso_jax.swarm`; `ahpso_jax.training` turns these into
one compiled program.
"""
