"""A trained policy's episode as an animation, drawn with matplotlib and saved as a GIF (Pillow).

MuJoCo's own renderer needs an OpenGL context (EGL or OSMesa), which a headless
CPU machine or a CI runner usually lacks, so the frames are drawn from the
observations instead. A task with a pose in `POSE` (the cart's position and the
pole's angle in its observation) is drawn as a cart and pole; any other task
(a gymnax one, a user's own) as its observation and action over the episode,
a cursor marking the step. The episode is played in one compiled scan with the
deterministic policy; frames stop at the episode's end.
"""

from __future__ import annotations

from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from ahpso_jax.algos import networks
from ahpso_jax.run import run_dir as run_dir_lib
from ahpso_jax.training import make_env, make_policy_actor

# env -> (index of the cart position in obs, index of the pole angle, pole length in m, half track in m)
POSE = {
    "cartpole": (0, 2, 1.0, 2.4),
    "cartpole_mjx": (0, 2, 1.0, 2.4),
    "inverted_pendulum": (0, 1, 0.6, 1.0),
}


def play_episode(run_dir, seed_index: int = 0, seed: int = 0):
    """(observations [steps + 1, obs], actions [steps, action_size], return) of one deterministic
    episode of seed `seed_index`'s saved actor, from the start state drawn with `seed`."""
    run_dir = Path(run_dir)
    run_dir_lib.require_complete(run_dir)
    cfg = run_dir_lib.load_config(run_dir)
    env = make_env(cfg)
    actor = make_policy_actor(env, cfg)
    params = run_dir_lib.load_params(run_dir / run_dir_lib.PARAMS_FILE)["actor"]
    num_seeds = jax.tree.leaves(params)[0].shape[0]
    if not 0 <= seed_index < num_seeds:
        raise ValueError(f"seed_index={seed_index} out of range; this run has {num_seeds} seed(s)")
    params = jax.tree.map(lambda x: np.asarray(x[seed_index]), params)

    @jax.jit
    def play(key):
        def step(carry, _):
            state, alive = carry
            action = networks.mode(actor.apply(params, state.obs), env.discrete)
            state_next, out = env.step(key, state, action)
            played = jnp.reshape(action, (-1,)).astype(jnp.float32)
            return (state_next, alive & ~out.done), (out.final_obs, played, out.reward * alive, alive)

        start = env.reset(key)
        _, (obs, actions, rewards, alive) = jax.lax.scan(step, (start, jnp.bool_(True)), None, env.max_episode_steps)
        return start.obs, obs, actions, rewards.sum(), alive.sum()

    first, obs, actions, total, steps = jax.device_get(play(jax.random.PRNGKey(seed)))
    return np.concatenate([first[None], obs[: int(steps)]]), actions[: int(steps)], float(total)


def save_gif(observations: np.ndarray, env_name: str, path, fps: int = 25, every: int = 2,
             title: str = "") -> Path:
    """Draw every `every`-th observation's cart and pole and write them to `path` as a GIF
    (at 0.02 s per env step, `every=2` and 25 fps play in real time)."""
    from matplotlib.animation import FuncAnimation, PillowWriter
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.patches import Rectangle

    ix, itheta, length, track = POSE[env_name]
    frames = observations[::every]
    fig = Figure(figsize=(5, 2.6), dpi=80)  # no pyplot: a notebook's own backend is left as it is
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    ax.set_xlim(-track - 0.3, track + 0.3)
    ax.set_ylim(-0.3, length + 0.2)
    ax.set_aspect("equal")
    ax.axhline(0, color="0.6", lw=1)
    for side in (-track, track):
        ax.axvline(side, color="0.8", lw=1, ls="--")
    cart = Rectangle((0, -0.1), 0.4, 0.2, color="tab:blue")
    ax.add_patch(cart)
    (pole,) = ax.plot([], [], lw=4, color="tab:orange", solid_capstyle="round")
    label = ax.text(0.02, 0.92, "", transform=ax.transAxes, fontsize=8)
    ax.set_yticks([])
    ax.set_title(title, fontsize=9)
    fig.tight_layout()

    def draw(k):
        x, theta = float(frames[k][ix]), float(frames[k][itheta])
        cart.set_x(x - 0.2)
        pole.set_data([x, x + length * np.sin(theta)], [0, length * np.cos(theta)])
        label.set_text(f"step {k * every}")
        return cart, pole, label

    path = Path(path)
    FuncAnimation(fig, draw, frames=len(frames)).save(path, writer=PillowWriter(fps=fps))
    return path


def save_trace_gif(observations: np.ndarray, actions: np.ndarray, path, fps: int = 25, every: int = 2,
                   title: str = "") -> Path:
    """The fallback for a task without a pose: every observation dimension (top) and action
    dimension (bottom) over the episode, a cursor moving along every `every`-th step."""
    from matplotlib.animation import FuncAnimation, PillowWriter
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(5.5, 3.6), dpi=80)
    FigureCanvasAgg(fig)
    ax_obs, ax_act = fig.subplots(2, 1, sharex=True, height_ratios=(2, 1))
    steps = np.arange(len(observations))
    shown = observations.reshape(len(observations), -1)[:, :12]  # at most 12 lines: a legible plot
    for j in range(shown.shape[1]):
        ax_obs.plot(steps, shown[:, j], lw=1, label=f"obs[{j}]")
    ax_obs.legend(fontsize=6, ncol=4, loc="upper right")
    ax_obs.set_ylabel("observation", fontsize=8)
    for j in range(actions.shape[1]):
        ax_act.step(np.arange(len(actions)), actions[:, j], lw=1, where="post", label=f"action[{j}]")
    ax_act.set_ylabel("action", fontsize=8)
    ax_act.set_xlabel("step", fontsize=8)
    ax_obs.set_title(title, fontsize=9)
    cursors = [ax.axvline(0, color="0.3", lw=1) for ax in (ax_obs, ax_act)]
    fig.tight_layout()

    def draw(k):
        for cursor in cursors:
            cursor.set_xdata([k * every, k * every])
        return cursors

    path = Path(path)
    FuncAnimation(fig, draw, frames=max(1, -(-len(observations) // every))).save(path, writer=PillowWriter(fps=fps))
    return path


def render_run(run_dir, path, seed_index: int = 0, seed: int = 0) -> tuple[Path, float]:
    """One deterministic episode of a run's policy as a GIF at `path`: the cart and pole where
    the task has a `POSE`, else its observation and action over time. Returns (path, its return)."""
    observations, actions, total = play_episode(run_dir, seed_index, seed)
    cfg = run_dir_lib.load_config(Path(run_dir))
    title = f"{cfg.algo} on {cfg.env}, seed {cfg.seed + seed_index}: return {total:.0f}"
    if cfg.env in POSE:
        return save_gif(observations, cfg.env, path, title=title), total
    return save_trace_gif(observations, actions, path, title=title), total
