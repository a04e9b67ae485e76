"""Environments by name: `make(name, **overrides) -> Env`."""

from __future__ import annotations

from ahpso_jax.envs.core import Env, EnvState, StepOutput
from ahpso_jax.envs.gymnax_cartpole import make_cartpole
from ahpso_jax.envs.mjx_envs import make_cartpole_mjx, make_inverted_pendulum

_MAKERS = {
    "cartpole": make_cartpole,
    "cartpole_mjx": make_cartpole_mjx,
    "inverted_pendulum": make_inverted_pendulum,
}
ENV_NAMES = tuple(_MAKERS)


def make(name: str, **overrides) -> Env:
    """Build an environment; overrides: `max_episode_steps` (default 500)."""
    if name not in _MAKERS:
        raise ValueError(f"unknown env {name!r}; valid: {', '.join(ENV_NAMES)}")
    overrides = {k: v for k, v in overrides.items() if v is not None}
    return _MAKERS[name](**overrides)


__all__ = ["Env", "EnvState", "StepOutput", "ENV_NAMES", "make"]
