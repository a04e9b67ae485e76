"""Environments by name: `make(name, **overrides) -> Env`.

Names: the built-in tasks (`BUILTIN`), `gymnax/<id>` for any gymnax
environment (`gymnax_env.py`), `brax/<name>` for Brax's tasks on a chosen
physics backend (`brax_env.py`), and whatever a user has added with
`register(name, make_fn)`. `check_name(name)` says, in one line, why a name is
not one of them.
"""

from __future__ import annotations

import dataclasses
from typing import Callable

from ahpso_jax.envs import brax_env, gymnax_env
from ahpso_jax.envs.core import Env, EnvState, StepOutput, with_noise
from ahpso_jax.envs.gymnax_cartpole import make_cartpole
from ahpso_jax.envs.gymnax_env import from_gymnax
from ahpso_jax.envs.mjx_envs import make_cartpole_mjx, make_inverted_pendulum
from ahpso_jax.errors import ConfigError

# built-in makers take max_episode_steps and the pole's scales (robustness evaluation)
BUILTIN = {
    "cartpole": make_cartpole,
    "cartpole_mjx": make_cartpole_mjx,
    "inverted_pendulum": make_inverted_pendulum,
}
ENV_NAMES = tuple(BUILTIN)
_REGISTERED: dict[str, Callable[[], Env]] = {}  # register(): a user's own


def register(name: str, make_fn: Callable[[], Env]) -> None:
    """Make `make_fn() -> Env` available as `env=<name>` (the CLI's `train.main` in the same
    process, `config.load`, `envs.make`). Its time limit is the Env's `max_episode_steps`, which
    the `max_episode_steps=` key overrides; nothing else is asked of it."""
    prefixes = (gymnax_env.PREFIX, brax_env.PREFIX)
    if not isinstance(name, str) or not name or "=" in name or name.startswith(prefixes) or name in BUILTIN:
        raise ValueError(f"register: {name!r} cannot be an env name (empty, has '=', starts with "
                         f"{' or '.join(map(repr, prefixes))}, or is built in: {', '.join(BUILTIN)})")
    if not callable(make_fn):
        raise ValueError(f"register({name!r}, ...): make_fn must be a callable returning an envs.Env")
    _REGISTERED[name] = make_fn


WITH_PROGRESS = tuple(f"{gymnax_env.PREFIX}{i}" for i in gymnax_env.PROGRESS_IDS)  # built-in envs with Env.progress


def names() -> list[str]:
    """Every name `make` takes, with `gymnax/<id>` for gymnax's."""
    return [*BUILTIN, *_REGISTERED, f"{gymnax_env.PREFIX}<id>", f"{brax_env.PREFIX}<name>"]


def check_name(name: str, backend: str = "mjx") -> None:
    """ConfigError, one line, unless `make(name, backend=backend)` can build it (gymnax ids and
    Brax names are checked against their libraries' registries)."""
    if name in BUILTIN or name in _REGISTERED:
        return
    if name.startswith(gymnax_env.PREFIX):
        gymnax_env.check_id(name[len(gymnax_env.PREFIX):])
        return
    if name.startswith(brax_env.PREFIX):
        brax_env.check(name, backend)
        return
    raise ConfigError(f"env={name!r} is not an environment; valid: {', '.join(names())}")


def as_env(env) -> Env:
    """`env` as an `Env`: an `Env` as it is; a gymnax `Environment`, or an `(Environment, params)`
    pair, through `from_gymnax`."""
    if isinstance(env, Env):
        return env
    if isinstance(env, tuple) and len(env) == 2 and hasattr(env[0], "step_env"):
        return from_gymnax(*env)
    if hasattr(env, "step_env") and hasattr(env, "reset_env"):
        return from_gymnax(env)
    raise TypeError(f"env: expected an envs.Env, a gymnax Environment or (Environment, params); got "
                    f"{type(env).__name__}")


def make(name: str, max_episode_steps: int | None = None, pole_mass_scale: float = 1.0,
         pole_length_scale: float = 1.0, obs_noise: float = 0.0, action_noise: float = 0.0,
         backend: str = "mjx", env_kwargs: dict | None = None) -> Env:
    """Build an environment. The defaults are the task as trained on; the rest perturb it
    (robustness evaluation, experiments/reproduce.py):

    - `max_episode_steps`: the time limit (None: the env's own; 500 for the built-in tasks);
    - `pole_mass_scale`, `pole_length_scale` (built-in tasks only): the pole's mass and length
      times this factor; the pole is a uniform rod, so its centre of mass moves with its length
      and its inertia scales as mass x length^2. The cart, forces and termination tests stay;
    - `obs_noise`, `action_noise`: sensor and actuator noise (`core.with_noise`);
    - `backend`: Brax's physics pipeline for `brax/<name>` (`brax_env.BACKENDS`);
    - `env_kwargs` (`gymnax/<id>` only): keyword arguments of `gymnax.make(id, ...)`, e.g.
      `{"size": 20}` for DeepSea-bsuite.
    """
    check_name(name, backend)
    for key, value in (("pole_mass_scale", pole_mass_scale), ("pole_length_scale", pole_length_scale)):
        if not value > 0:
            raise ValueError(f"{key}={value!r}: must be > 0")
    for key, value in (("obs_noise", obs_noise), ("action_noise", action_noise)):
        if not value >= 0:
            raise ValueError(f"{key}={value!r}: must be >= 0")
    if max_episode_steps is not None and max_episode_steps < 1:
        raise ValueError(f"max_episode_steps={max_episode_steps!r}: must be >= 1")
    if name not in BUILTIN and (pole_mass_scale, pole_length_scale) != (1.0, 1.0):
        raise ValueError(f"env={name!r} has no pole to scale (pole_mass_scale, pole_length_scale: built-in tasks only)")
    if env_kwargs and not name.startswith(gymnax_env.PREFIX):
        raise ConfigError(f"env_kwargs={dict(env_kwargs)!r}: only gymnax/<id> envs take keyword arguments; "
                         f"env={name!r} does not")
    if name in BUILTIN:
        kwargs = {} if max_episode_steps is None else {"max_episode_steps": max_episode_steps}
        env = BUILTIN[name](pole_mass_scale=pole_mass_scale, pole_length_scale=pole_length_scale, **kwargs)
    elif name.startswith(gymnax_env.PREFIX):
        env = gymnax_env.make_gymnax(name[len(gymnax_env.PREFIX):], max_episode_steps, env_kwargs)
    elif name.startswith(brax_env.PREFIX):
        env = brax_env.make_brax(name, backend, max_episode_steps)
    else:
        env = _REGISTERED[name]()
        if not isinstance(env, Env):
            raise TypeError(f"env={name!r}: its make_fn returned a {type(env).__name__}, not an envs.Env")
        if max_episode_steps is not None:
            env = dataclasses.replace(env, max_episode_steps=max_episode_steps)
    if env.discrete and action_noise > 1:
        raise ValueError(f"action_noise={action_noise!r}: on the discrete {name} it is a probability, in [0, 1]")
    return with_noise(env, obs_noise, action_noise)


__all__ = ["Env", "EnvState", "StepOutput", "BUILTIN", "ENV_NAMES", "as_env", "check_name", "from_gymnax", "make", "names",
           "register", "with_noise"]
