"""The algorithms by name (`algo=`), and the small protocol each one meets.

An algorithm is an `Algorithm`: `make(env, cfg, num_iterations)` returns its
`Segments`, three pure functions the trainer (`training.py`) scans:

- `init(key) -> state`: a pytree, everything the algorithm carries;
- `segment(state, index) -> (state, metrics)`: one step of the outer scan (`index`: the
  segment's index in the run, an int32 scalar, the same for every seed: not batched), which is
  `iterations_per_segment(cfg)` PPO-sized iterations (`ppo.num_envs *
  ppo.num_steps` env steps of the learner's own each). `metrics` maps names to
  arrays `[iterations_per_segment]`; every algorithm returns `return_mean`
  (the mean return of the training episodes that ended, NaN if none) and
  `episodes`; swarm env steps go in `env_steps_swarm_phase` (0 where none);
  the rest are the algorithm's own (`metrics.csv` columns);
- `params_of(state) -> {"actor": ..., "critic": ...}`: what the run saves;
  `make_actor(env, cfg)` is the Flax module those actor params belong to.

`groups` names the config groups it reads (their `SWEEPABLE` keys can be
swept), `check(cfg)` raises `ConfigError` for settings of those groups that are
fine alone but not together, and `unit` names a segment on the progress bar.
Adding an algorithm: its module, its config group (`config.py`), and one
`register` call (docs/extending.md).
"""

from __future__ import annotations

from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp

from ahpso_jax.algos import ddpg, hybrid, networks, population, ppo
from ahpso_jax import envs
from ahpso_jax import sweep as sweep_lib
from ahpso_jax.errors import ConfigError


class Segments(NamedTuple):
    init: Callable  # key -> state
    segment: Callable  # (state, index) -> (state, {name: [iterations_per_segment]})
    params_of: Callable  # state -> {"actor": ..., "critic": ...}


class Algorithm(NamedTuple):
    make: Callable  # (env, cfg, num_iterations) -> Segments
    make_actor: Callable  # (env, cfg) -> the actor module of the saved params
    groups: tuple  # the config groups it reads
    iterations_per_segment: Callable = lambda cfg: 1
    unit: str = "it"
    check: Callable = lambda cfg: None
    # real env steps of one PPO-sized iteration, per row: one rollout, or a population's N
    steps_per_iteration: Callable = lambda cfg: cfg.ppo.num_envs * cfg.ppo.num_steps


def one_iteration_segments(make_iteration: Callable) -> Callable:
    """`make` for an algorithm whose segment is one iteration: `make_iteration(env, cfg, n) ->
    (init, iteration)`, `iteration(state) -> (state, {name: scalar})`, and a state with `.params`."""

    def make(env, cfg, num_iterations) -> Segments:
        init, iteration = make_iteration(env, cfg, num_iterations)

        def segment(state, index):
            state, metrics = iteration(state)
            return state, jax.tree.map(lambda x: x[None], metrics)

        return Segments(init, segment, lambda state: state.params)

    return make


def make_hybrid_segments(env, cfg, num_iterations) -> Segments:
    """A segment is a cycle: `swarm.interval` PPO iterations, then the phase, whose metrics fill
    the cycle's last iteration (NaN on the others; the step counts 0)."""
    interval = cfg.swarm.interval
    init, cycle, _ = hybrid.make_hybrid(env, cfg, num_iterations)

    def segment(state, index):
        state, metrics, phase = cycle(state, index)
        last = jnp.arange(interval) == interval - 1
        for name, value in phase.items():
            metrics[name] = jnp.where(last, value, 0 if name in hybrid.STEP_METRICS else jnp.nan)
        return state, metrics

    return Segments(init, segment, lambda state: state.ppo.params)


def _check_hybrid(cfg) -> None:
    batch, interval = cfg.ppo.num_envs * cfg.ppo.num_steps, cfg.swarm.interval
    if cfg.total_timesteps < batch * interval:
        raise ConfigError(f"total_timesteps={cfg.total_timesteps} must be >= ppo.num_envs * ppo.num_steps * "
                          f"swarm.interval = {batch * interval} (one AHPSO-PPO cycle)")
    if cfg.eval_every % interval:
        raise ConfigError(f"eval_every={cfg.eval_every} must be a multiple of swarm.interval={interval} "
                          "(AHPSO-PPO's evaluations fall between cycles)")
    if cfg.swarm.progress_weight > 0 or cfg.swarm.adopt_gain != 1:  # what the env must have
        kwargs = cfg.get("env_kwargs") or {}
        env = envs.make(cfg.env, backend=cfg.env_backend, env_kwargs=dict(kwargs))
        if cfg.swarm.progress_weight > 0 and env.progress is None:
            raise ConfigError(f"swarm.progress_weight={cfg.swarm.progress_weight} needs an env with a known axis of "
                              f"progress (Env.progress); env={cfg.env!r} has none; valid: {', '.join(envs.WITH_PROGRESS)}")
        if cfg.swarm.adopt_gain != 1 and not env.discrete:
            raise ConfigError(f"swarm.adopt_gain={cfg.swarm.adopt_gain} needs discrete actions (it scales logits); "
                              f"env={cfg.env!r} is continuous")


def _check_ddpg(cfg) -> None:
    batch, d = cfg.ppo.num_envs * cfg.ppo.num_steps, cfg.ddpg
    if batch % d.num_envs:
        raise ConfigError(f"ddpg.num_envs={d.num_envs} must divide ppo.num_envs * ppo.num_steps = {batch} "
                          "(one iteration)")
    if cfg.ppo.normalize_obs:
        raise ConfigError("ppo.normalize_obs=true is PPO's (algo=ppo, ahpso_ppo); DDPG has no observation "
                          "normalisation")
    if d.warmup_steps >= cfg.total_timesteps:
        raise ConfigError(f"ddpg.warmup_steps={d.warmup_steps} must be < total_timesteps={cfg.total_timesteps} "
                          "(no update would ever run)")


def make_population_segments(env, cfg, num_iterations) -> Segments:
    """A segment is `population.interval` PPO iterations of every member, then a population step."""
    return Segments(*population.make_population(env, cfg, num_iterations))


def _population_steps(cfg) -> int:
    return cfg.population.size * cfg.ppo.num_envs * cfg.ppo.num_steps


def _check_population(cfg) -> None:
    p, batch = cfg.population, _population_steps(cfg)
    if cfg.total_timesteps < batch * p.interval:
        raise ConfigError(f"total_timesteps={cfg.total_timesteps} must be >= population.size * ppo.num_envs * "
                          f"ppo.num_steps * population.interval = {batch * p.interval} (one population step; "
                          "total_timesteps counts every member's steps)")
    if cfg.eval_every % p.interval:
        raise ConfigError(f"eval_every={cfg.eval_every} must be a multiple of population.interval={p.interval} "
                          "(pbt_ppo's evaluations fall between population steps)")
    searched = {f"ppo.{k}" for k in p.search}
    for key in sweep_lib.swept(cfg):
        if key in searched:
            raise ConfigError(f"sweep.{key}: {key} is searched by the population (population.search); "
                              "sweep another key or drop it from population.search")


ALGORITHMS: dict[str, Algorithm] = {}


def register(name: str, algorithm: Algorithm) -> None:
    """Make `algorithm` available as `algo=<name>`."""
    ALGORITHMS[name] = algorithm


def get(name: str) -> Algorithm:
    if name not in ALGORITHMS:
        raise ConfigError(f"algo={name!r} is not an algorithm; valid: {', '.join(ALGORITHMS)}")
    return ALGORITHMS[name]


def _ppo_actor(env, cfg):
    return networks.make_actor(env, cfg.network, cfg.ppo.normalize_obs)


register("ahpso_ppo", Algorithm(make_hybrid_segments, _ppo_actor, ("ppo", "network", "swarm"),
                                lambda cfg: cfg.swarm.interval, "cycle", _check_hybrid))
register("ppo", Algorithm(one_iteration_segments(ppo.make_ppo), _ppo_actor, ("ppo", "network")))
register("ddpg", Algorithm(one_iteration_segments(ddpg.make_ddpg), ddpg.make_actor, ("ddpg",), check=_check_ddpg))
register("pbt_ppo", Algorithm(make_population_segments, _ppo_actor, ("ppo", "network", "population"),
                              lambda cfg: cfg.population.interval, "step", _check_population, _population_steps))
