"""`brax/<name>`: Brax's tasks (`brax.envs.get_environment`) on a chosen physics backend.

`env_backend` picks Brax's pipeline: `mjx` (the default, MuJoCo's JAX port),
`generalized`, `positional` or `spring`. Only Brax's own transition is used:
its `done` is the termination; the time limit (1000 steps, Brax's training
default, unless `max_episode_steps` says otherwise) and the auto-reset are
`core.Env`'s. Actions are in [-1, 1] per dimension, the range Brax's own PPO
and SAC act in.

A Brax state is large (the whole pipeline state: every body's pose and
velocity, contacts). So the env is marked `reset_pool`: a rollout draws one
fresh start state per env (not one per env per step, as for the small states
of the other tasks), and an env that ends twice within one rollout starts the
second episode from the same state (Brax's own `AutoResetWrapper` restarts
each env from one start state for the whole run). Measured in
docs/performance.md ("Brax resets").

Brax's deprecation warnings (its MJX pipeline reads fields MJX has moved) are
silenced while its functions are traced; they are not ours to act on.
"""

from __future__ import annotations

import contextlib
import warnings

import chex
import jax

from ahpso_jax.envs.core import Env
from ahpso_jax.errors import ConfigError

PREFIX = "brax/"
BACKENDS = ("mjx", "generalized", "positional", "spring")
MAX_EPISODE_STEPS = 1000


@contextlib.contextmanager
def _quiet():
    """Brax's warnings off: its MJX pipeline's DeprecationWarnings (fields MJX has moved) and the
    UserWarning that Brax's pipelines are no longer maintained (both Brax's to act on, not the
    user's). MJX is imported first the way our MJX tasks import it (its Warp probe silenced)."""
    from ahpso_jax.envs.mjx_envs import _import_mjx

    _import_mjx()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        warnings.simplefilter("ignore", FutureWarning)
        warnings.filterwarnings("ignore", message="Brax System, piplines and environments are not actively",
                                category=UserWarning)
        yield


def registered() -> list[str]:
    with _quiet():
        try:
            from brax import envs as brax_envs
        except ImportError:
            raise ConfigError("env=brax/...: Brax is not installed; pip install -e '.[brax]' (brax==0.14.2)") from None

        return sorted(brax_envs._envs)  # brax keeps its registry there; get_environment reads it


def check(name: str, backend: str) -> None:
    env_name = name[len(PREFIX):]
    if env_name not in registered():
        raise ConfigError(f"env={name!r} is not a Brax environment; valid: "
                          + ", ".join(PREFIX + e for e in registered()))
    if backend not in BACKENDS:
        raise ConfigError(f"env_backend={backend!r} is not a Brax backend; valid: {', '.join(BACKENDS)}")


def make_brax(name: str, backend: str = "mjx", max_episode_steps: int | None = None) -> Env:
    check(name, backend)
    with _quiet():
        from brax import envs as brax_envs

        brax_env = brax_envs.get_environment(name[len(PREFIX):], backend=backend)
        # Brax's `observation_size` runs a reset op by op (~30 s for the MJX inverted pendulum on
        # this CPU); the reset's shapes need only its trace
        obs_size = int(jax.eval_shape(brax_env.reset, jax.random.PRNGKey(0)).obs.shape[-1])

    def core_reset(key):
        with _quiet():
            state = brax_env.reset(key)
        return state, state.obs

    def core_step(state, action):
        with _quiet():
            state = brax_env.step(state, action)
        chex.assert_shape(state.obs, (obs_size,), custom_message=f"{name}: the observation")
        chex.assert_rank([state.reward, state.done], 0, custom_message=f"{name}: reward and done must be scalars")
        return state, state.obs, state.reward, state.done > 0.5

    return Env(name=name, obs_size=obs_size, action_size=int(brax_env.action_size),
               num_actions=None, action_low=-1.0, action_high=1.0,
               max_episode_steps=max_episode_steps or MAX_EPISODE_STEPS, core_reset=core_reset, core_step=core_step,
               reset_pool=True)
