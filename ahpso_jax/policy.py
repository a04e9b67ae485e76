"""`load_policy(run_dir)`: a trained actor as a plain numpy callable."""

from __future__ import annotations

from pathlib import Path

import jax
import numpy as np
from omegaconf import OmegaConf

from ahpso_jax import config as config_lib
from ahpso_jax import networks
from ahpso_jax import run_dir as run_dir_lib
from ahpso_jax.training import make_env, make_policy_actor


def load_policy(run_dir, seed_index: int = 0):
    """Return `policy(obs) -> action` for seed number `seed_index` of a run.

    Deterministic (argmax for discrete actions, the Gaussian mean for continuous
    ones), in the environment's own units: an `int` for `cartpole` and
    `cartpole_mjx`, a float array of shape (1,) in [-3, 3] for
    `inverted_pendulum`. Accepts one observation `(obs_size,)` or a batch
    `(n, obs_size)`; there is no observation normalisation to apply.
    """
    run_dir = Path(run_dir)
    cfg = config_lib.from_container(OmegaConf.to_container(OmegaConf.load(run_dir / "config.yaml")))
    env = make_env(cfg)
    actor = make_policy_actor(env, cfg)
    params = run_dir_lib.load_params(run_dir / run_dir_lib.PARAMS_FILE)["actor"]
    num_seeds = jax.tree.leaves(params)[0].shape[0]
    if not 0 <= seed_index < num_seeds:
        raise ValueError(f"seed_index={seed_index} out of range; this run has {num_seeds} seed(s)")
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
