"""AHPSO-PPO (paper section 4, Algorithm 1): PPO whose actor a swarm refines.

One *cycle* is `swarm.interval` PPO iterations (the PPO of `ppo.py`, as it is)
followed by one swarm phase; the trainer scans cycles. A phase:

- particles are the actor's parameters, flattened: particle 0 is the current
  PPO actor exactly, the others are it plus N(0, `swarm.init_scale`^2) noise.
  For a Gaussian actor the state-independent log-std is left out of the
  particle (it does not change a deterministic policy, so the swarm would only
  drift it); it stays PPO's.
- fitness f = -(mean return of `swarm.episodes` episodes), deterministic
  actions by default (`swarm.deterministic`). Episodes are fixed-length,
  masked scans of `max_episode_steps` (no early exit), so a phase costs exactly
  particles x episodes x max_episode_steps x iterations env steps, all counted.
  Within one swarm iteration every particle plays from the same start states
  (common random numbers), so their fitnesses are compared on equal terms.
- at the end the actor becomes gbest (theta <- G_best). gbest is never worse
  than particle 0 on the fitness it was chosen on, because particle 0's first
  evaluation is a candidate.
- the critic and the optimiser state go on untouched. Adam's moments are kept:
  gbest sits within a few swarm steps of the PPO actor (velocities clipped to
  `swarm.v_max` a step), so the moment estimates still describe the local
  gradient scale; resetting them would restart Adam's bias correction and
  distort the next steps' sizes for every parameter, the critic's included.

PPO's random stream is not touched by the swarm (the swarm draws from its own
key), so `swarm.iterations=0` trains exactly as `algo=ppo` (tested bit for bit).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
from flax import struct
from jax.flatten_util import ravel_pytree

from ahpso_jax import networks, ppo, swarm
from ahpso_jax.envs import Env
from ahpso_jax.evaluation import make_evaluate

PHASE_METRICS = ("swarm_start_return", "swarm_best_return", "swarm_gain", "swarm_mutations")
SWARM_KEY_SALT = 0x5A4B  # the swarm's stream: fold_in(seed key, salt); PPO's own split is unchanged


@struct.dataclass
class HybridState:
    ppo: ppo.PPOState
    swarm_key: jax.Array


def swarm_config(cfg) -> swarm.AHPSOConfig:
    """The optimiser's config from the CLI's `swarm.*` keys of the same names (bounds stay unbounded)."""
    names = {f.name for f in dataclasses.fields(swarm.AHPSOConfig)} & set(cfg.swarm)
    values = {name: cfg.swarm[name] for name in names}
    values["iterations"] = max(1, values["iterations"])  # 0 switches the phase off; the config needs >= 1
    return swarm.AHPSOConfig(**values)


def split_log_std(actor_params) -> tuple[Any, Any]:
    """(what the swarm optimises, what it leaves alone): the Gaussian log-std, if any, is left out."""
    inner = dict(actor_params["params"])
    log_std = inner.pop("log_std", None)
    return {"params": inner}, log_std


def join_log_std(swarmed, log_std):
    if log_std is None:
        return swarmed
    return {"params": {**swarmed["params"], "log_std": log_std}}


def swarm_env_steps_per_phase(env: Env, cfg) -> int:
    s = cfg.swarm
    return s.num_particles * s.episodes * env.max_episode_steps * s.iterations


def make_hybrid(env: Env, cfg, num_iterations: int):
    """Returns (init, cycle, phase).

    `cycle(state) -> (state, per-iteration PPO metrics [interval], phase metrics)`;
    `phase(actor_params, key) -> (new actor params, phase metrics, final SwarmState, history)`.
    """
    ppo_init, ppo_iteration = ppo.make_ppo(env, cfg, num_iterations)
    actor = networks.make_actor(env, cfg.network)
    # each particle has its own weights: many tiny matmuls, summed pairwise (see networks.pairwise_dot)
    evaluate = make_evaluate(env, actor.clone(dot_general=networks.pairwise_dot), deterministic=cfg.swarm.deterministic)
    swarm_cfg = swarm_config(cfg)
    interval, episodes = cfg.swarm.interval, cfg.swarm.episodes
    swarm_on = cfg.swarm.iterations > 0

    def init(key) -> HybridState:
        return HybridState(ppo_init(key), jax.random.fold_in(key, SWARM_KEY_SALT))

    def phase(actor_params, key):
        """One swarm phase from the current actor; returns (new actor params, phase metrics)."""
        swarmed, log_std = split_log_std(actor_params)
        x0, unravel = ravel_pytree(swarmed)

        def fitness(key, positions):  # [P, D] -> [P]; the same episode key for every particle
            params = jax.vmap(lambda x: join_log_std(unravel(x), log_std))(positions)
            returns = jax.vmap(lambda p: evaluate(p, key, episodes))(params)
            return -returns.mean(axis=1)

        final, history = swarm.run_population(fitness, x0, key, swarm_cfg)
        start_fitness = history["particle0_fitness"][0]  # particle 0 = the PPO actor, first evaluation
        metrics = {
            "swarm_start_return": -start_fitness,
            "swarm_best_return": -final.gbest_fitness,
            "swarm_gain": start_fitness - final.gbest_fitness,
            "swarm_mutations": history["mutated"].sum(),
        }
        return join_log_std(unravel(final.gbest), log_std), metrics, final, history

    def cycle(state: HybridState):
        ppo_state, ppo_metrics = jax.lax.scan(lambda s, _: ppo_iteration(s), state.ppo, None, interval)
        swarm_key, k_phase = jax.random.split(state.swarm_key)
        if swarm_on:
            actor_params, phase_metrics, _, _ = phase(ppo_state.params["actor"], k_phase)
            ppo_state = ppo_state.replace(params={**ppo_state.params, "actor": actor_params})
        else:
            phase_metrics = {k: jnp.float32(jnp.nan) for k in PHASE_METRICS}
        return HybridState(ppo_state, swarm_key), ppo_metrics, phase_metrics

    return init, cycle, phase
