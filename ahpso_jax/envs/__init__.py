"""Environments by name: `make(name, **overrides) -> Env`."""

from __future__ import annotations

from ahpso_jax.envs.core import Env, EnvState, StepOutput, with_noise
from ahpso_jax.envs.gymnax_cartpole import make_cartpole
from ahpso_jax.envs.mjx_envs import make_cartpole_mjx, make_inverted_pendulum

_MAKERS = {
    "cartpole": make_cartpole,
    "cartpole_mjx": make_cartpole_mjx,
    "inverted_pendulum": make_inverted_pendulum,
}
ENV_NAMES = tuple(_MAKERS)


def make(name: str, max_episode_steps: int | None = None, pole_mass_scale: float = 1.0,
         pole_length_scale: float = 1.0, obs_noise: float = 0.0, action_noise: float = 0.0) -> Env:
    """Build an environment. The defaults are the task as trained on; the rest perturb it
    (robustness evaluation, experiments/reproduce.py):

    - `max_episode_steps`: the time limit (None: 500);
    - `pole_mass_scale`, `pole_length_scale`: the pole's mass and length times this factor; the
      pole is a uniform rod, so its centre of mass moves with its length and its inertia
      scales as mass x length^2. The cart, forces and termination tests stay as they are;
    - `obs_noise`, `action_noise`: sensor and actuator noise (`core.with_noise`).
    """
    if name not in _MAKERS:
        raise ValueError(f"unknown env {name!r}; valid: {', '.join(ENV_NAMES)}")
    for key, value in (("pole_mass_scale", pole_mass_scale), ("pole_length_scale", pole_length_scale)):
        if not value > 0:
            raise ValueError(f"{key}={value!r}: must be > 0")
    for key, value in (("obs_noise", obs_noise), ("action_noise", action_noise)):
        if not value >= 0:
            raise ValueError(f"{key}={value!r}: must be >= 0")
    kwargs = {} if max_episode_steps is None else {"max_episode_steps": max_episode_steps}
    env = _MAKERS[name](pole_mass_scale=pole_mass_scale, pole_length_scale=pole_length_scale, **kwargs)
    if env.discrete and action_noise > 1:
        raise ValueError(f"action_noise={action_noise!r}: on the discrete {name} it is a probability, in [0, 1]")
    return with_noise(env, obs_noise, action_noise)


__all__ = ["Env", "EnvState", "StepOutput", "ENV_NAMES", "make", "with_noise"]
