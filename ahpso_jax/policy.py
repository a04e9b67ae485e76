"""A trained run's actors: `load_policy(run_dir)` as a plain numpy callable, and
`evaluate_run(run_dir, **env_options)` for every seed's returns, on the task or a perturbed one."""

from __future__ import annotations

from pathlib import Path

import jax
import numpy as np

from ahpso_jax.algos import networks
from ahpso_jax.algos.evaluation import make_evaluate
from ahpso_jax.run import run_dir as run_dir_lib
from ahpso_jax.training import compiler_options, make_env, make_policy_actor, shard_seeds


def _load(run_dir: Path):
    run_dir_lib.require_complete(run_dir)  # an incomplete run has no final params: say so, with the resume command
    return run_dir_lib.load_config(run_dir), run_dir_lib.load_params(run_dir / run_dir_lib.PARAMS_FILE)["actor"]


def evaluate_run(run_dir, episodes: int = 32, seed: int = 0, **env_options) -> np.ndarray:
    """Deterministic returns [seeds, episodes] of each seed's saved actor.

    The env is the run's, built with `training.make_env(cfg, **env_options)`
    (e.g. `pole_mass_scale=2.0` or `obs_noise=0.05`). Every seed plays the same `episodes`
    start states (and noise), drawn from `seed`, so seeds and runs are compared on the same
    episodes. One compiled program for all seeds, sharded over the host devices as training is.
    """
    run_dir = Path(run_dir)
    cfg, params = _load(run_dir)
    env = make_env(cfg, **env_options)
    evaluate = make_evaluate(env, make_policy_actor(env, cfg), deterministic=True)
    key = jax.random.PRNGKey(seed)
    params = shard_seeds(params)
    program = jax.jit(jax.vmap(lambda p: evaluate(p, key, episodes).returns))
    return np.asarray(program.lower(params).compile(compiler_options())(params))


def load_policy(run_dir, seed_index: int = 0):
    """Return `policy(obs) -> action` for seed number `seed_index` of a run (of a sweep: row
    `seed_index`, i.e. setting `seed_index // num_seeds`, seed `seed_index % num_seeds`).

    Deterministic (argmax for discrete actions, the Gaussian mean for continuous
    ones), in the environment's own units: an `int` for `cartpole` and
    `cartpole_mjx`, a float array of shape (1,) in [-3, 3] for
    `inverted_pendulum`. Accepts one observation `(obs_size,)` or a batch
    `(n, obs_size)`, raw from the environment: a run trained with `ppo.normalize_obs` carries
    its observation statistics in the params, and the policy applies them.
    """
    cfg, params = _load(Path(run_dir))
    env = make_env(cfg)
    actor = make_policy_actor(env, cfg)
    num_seeds = jax.tree.leaves(params)[0].shape[0]
    if not 0 <= seed_index < num_seeds:
        raise ValueError(f"seed_index={seed_index} out of range; this run has {num_seeds} seed(s) (rows, for a sweep)")
    params = jax.tree.map(lambda x: np.asarray(x[seed_index]), params)
    act = jax.jit(lambda obs: networks.mode(actor.apply(params, obs), env.discrete))

    def policy(obs):
        obs = np.asarray(obs, dtype=np.float32)
        if obs.shape[-1] != env.obs_size:
            raise ValueError(f"observation has shape {obs.shape}; {env.name} expects (..., {env.obs_size})")
        action = np.asarray(act(obs))
        if env.discrete and action.ndim == 0:
            return int(action)
        return action

    return policy
