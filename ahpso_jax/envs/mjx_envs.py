"""MJX environments: `cartpole_mjx` and `inverted_pendulum`.

Both own their MJCF (in `assets/`) and step it with `mujoco.mjx` directly.
Brax's `PipelineEnv` would add a per-step conversion to Brax's own state
(link transforms, contacts) that these tasks never read; the physics is the
same MJX call either way, and tests/test_envs.py compares the pendulum
against Brax's `inverted_pendulum` step for step.
"""

from __future__ import annotations

import contextlib
import io
import sys
from importlib import resources

import jax
import jax.numpy as jnp
from flax import struct

from ahpso_jax.envs.core import Env

# mujoco-mjx probes its optional Warp backend at import and prints these two lines to stdout
# when Warp is absent (it is: we step MJX's JAX backend). A new user reads them as errors.
_WARP_PROBE = ("Failed to import warp:", "Failed to import mujoco_warp:")


def _import_mjx():
    """`mujoco.mjx`, imported with exactly the Warp probe's two lines silenced; any other output passes."""
    if "mujoco.mjx" not in sys.modules:
        out = io.StringIO()
        with contextlib.redirect_stdout(out):
            import mujoco.mjx  # noqa: F401
        for line in out.getvalue().splitlines():
            if not line.startswith(_WARP_PROBE):
                print(line)
    from mujoco import mjx

    return mjx


def _load_model(filename: str, pole_mass_scale: float = 1.0, pole_length_scale: float = 1.0):
    """The MJX model; the scales perturb the body named "pole" as a uniform rod hinged at
    its end: mass x m, centre of mass x l, inertia x m l^2, then MuJoCo recomputes the
    quantities derived from them (`mj_setConst`)."""
    import mujoco

    mjx = _import_mjx()

    xml = resources.files("ahpso_jax.envs").joinpath("assets", filename).read_text()
    model = mujoco.MjModel.from_xml_string(xml)
    if (pole_mass_scale, pole_length_scale) != (1.0, 1.0):
        pole = model.body("pole").id
        model.body_mass[pole] *= pole_mass_scale
        model.body_ipos[pole] *= pole_length_scale
        model.body_inertia[pole] *= pole_mass_scale * pole_length_scale**2
        mujoco.mj_setConst(model, mujoco.MjData(model))
    return mjx.put_model(model)


@struct.dataclass
class PhysicsState:
    """What carries over between MJX steps: everything else in `mjx.Data` is
    recomputed by `mjx.step`'s forward pass. Keeping only this (instead of the
    whole `mjx.Data`) makes rollout carries and batched resets small."""

    qpos: jax.Array
    qvel: jax.Array
    qacc_warmstart: jax.Array


def _mjx_step(model, state: PhysicsState, ctrl, n_frames: int) -> PhysicsState:
    """`n_frames` MJX steps under a constant control, as one scanned step (one copy to compile)."""
    mjx = _import_mjx()

    template = mjx.make_data(model).replace(ctrl=ctrl)

    def frame(state, _):
        data = template.replace(qpos=state.qpos, qvel=state.qvel, qacc_warmstart=state.qacc_warmstart)
        data = mjx.step(model, data)
        return PhysicsState(data.qpos, data.qvel, data.qacc_warmstart), None

    return jax.lax.scan(frame, state, None, n_frames)[0]


def _reset_state(model, key, qpos_noise: float, qvel_noise: float) -> PhysicsState:
    k1, k2 = jax.random.split(key)
    qpos = jax.random.uniform(k1, (model.nq,), minval=-qpos_noise, maxval=qpos_noise)
    qvel = jax.random.uniform(k2, (model.nv,), minval=-qvel_noise, maxval=qvel_noise)
    return PhysicsState(qpos, qvel, jnp.zeros((model.nv,)))


def make_cartpole_mjx(max_episode_steps: int = 500, pole_mass_scale: float = 1.0,
                      pole_length_scale: float = 1.0) -> Env:
    """CartPole-v1 in MuJoCo: action 0 pushes with -10 N, 1 with +10 N.

    Observation (x, x_dot, theta, theta_dot) as in Gym; terminates when
    |x| > 2.4 m or |theta| > 12 degrees; reward 1 a step; reset uniform in
    [-0.05, 0.05] for all four state variables, as CartPole-v1.
    """
    model = _load_model("cartpole.xml", pole_mass_scale, pole_length_scale)
    theta_threshold = 12 * 2 * jnp.pi / 360

    def observe(phys):
        return jnp.stack([phys.qpos[0], phys.qvel[0], phys.qpos[1], phys.qvel[1]])

    def core_reset(key):
        phys = _reset_state(model, key, 0.05, 0.05)
        return phys, observe(phys)

    def core_step(phys, action):
        force = jnp.where(action == 1, 10.0, -10.0).reshape(1)
        phys = _mjx_step(model, phys, force, n_frames=1)
        obs = observe(phys)
        terminated = (jnp.abs(obs[0]) > 2.4) | (jnp.abs(obs[2]) > theta_threshold)
        return phys, obs, jnp.float32(1.0), terminated

    return Env(
        name="cartpole_mjx",
        obs_size=4,
        action_size=1,
        num_actions=2,
        action_low=0.0,
        action_high=1.0,
        max_episode_steps=max_episode_steps,
        core_reset=core_reset,
        core_step=core_step,
        max_step_reward=1.0,
    )


def make_inverted_pendulum(max_episode_steps: int = 500, pole_mass_scale: float = 1.0,
                           pole_length_scale: float = 1.0) -> Env:
    """InvertedPendulum: force in [-3, 3] (gear 100), 2 x 0.02 s per env step.

    Observation (cart x, pole angle, cart velocity, pole angular velocity) as in
    Brax and Gymnasium; terminates when |angle| > 0.2 rad; reset uniform in
    [-0.01, 0.01]. Reward is Gymnasium v5's: 1 for each step that does not
    terminate, 0 on the terminating step (Brax pays 1 there too). A policy
    that balances for the whole episode scores `max_episode_steps` under both.
    """
    model = _load_model("inverted_pendulum.xml", pole_mass_scale, pole_length_scale)

    def observe(phys):
        return jnp.concatenate([phys.qpos, phys.qvel])

    def core_reset(key):
        phys = _reset_state(model, key, 0.01, 0.01)
        return phys, observe(phys)

    def core_step(phys, action):
        phys = _mjx_step(model, phys, action.reshape(1), n_frames=2)
        obs = observe(phys)
        terminated = (jnp.abs(obs[1]) > 0.2) | ~jnp.all(jnp.isfinite(obs))
        return phys, obs, 1.0 - terminated.astype(jnp.float32), terminated

    return Env(
        name="inverted_pendulum",
        obs_size=4,
        action_size=1,
        num_actions=None,
        action_low=-3.0,
        action_high=3.0,
        max_episode_steps=max_episode_steps,
        core_reset=core_reset,
        core_step=core_step,
        max_step_reward=1.0,
    )
