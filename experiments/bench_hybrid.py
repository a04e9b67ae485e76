"""What a swarm phase costs: AHPSO-PPO's cycle split into its PPO part and its swarm part.

    python experiments/bench_hybrid.py

For `cartpole` and `inverted_pendulum`, 1 and 8 seeds, Table 1 settings (20
particles, 20 iterations, 1 episode of 500 steps per fitness evaluation): wall
seconds of the PPO part of a cycle (5 iterations) and of one swarm phase,
the env steps of each, and the swarm evaluation's env steps/s against the raw
vmapped env at the same batch (particles x episodes x seeds). Prints and saves
experiments/results/bench_hybrid.{json,md}.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from ahpso_jax import config, hybrid, networks, ppo, training
from ahpso_jax.train import compiler_options

RESULTS = Path(__file__).parent / "results"
ENVS = ("cartpole", "inverted_pendulum")


def best_time(fn, *args, reps=3):
    compiled = jax.jit(fn).lower(*args).compile(compiler_options())
    jax.block_until_ready(compiled(*args))
    times = []
    for _ in range(reps):
        t0 = time.perf_counter()
        jax.block_until_ready(compiled(*args))
        times.append(time.perf_counter() - t0)
    return min(times)


def raw_env_rate(env, batch, steps=500):
    """Env steps/s of `batch` envs stepped `steps` times with random actions (no resets drawn in the loop)."""

    def run(key):
        state = jax.vmap(env.reset)(jax.random.split(key, batch))
        reset = state

        def body(state, key):
            if env.discrete:
                action = jax.random.randint(key, (batch,), 0, env.num_actions)
            else:
                action = jax.random.uniform(key, (batch, 1), minval=env.action_low, maxval=env.action_high)
            state, out = jax.vmap(env.step_with_reset)(state, action, reset)
            return state, out.final_obs.sum()

        return jax.lax.scan(body, state, jax.random.split(key, steps))[1].sum()

    return batch * steps / best_time(run, jax.random.PRNGKey(0))


def measure(env_name: str, num_seeds: int) -> dict:
    cfg = config.load([f"env={env_name}", "algo=ahpso_ppo"])
    env = training.make_env(cfg)
    n_iterations, steps_per_iteration = training.sizes(cfg)
    init, cycle, phase = hybrid.make_hybrid(env, cfg, n_iterations)
    _, ppo_iteration = ppo.make_ppo(env, cfg, n_iterations)
    keys = jax.random.split(jax.random.PRNGKey(0), num_seeds)
    states = jax.vmap(init)(keys)
    interval = cfg.swarm.interval

    def ppo_part(states):
        return jax.vmap(lambda s: jax.lax.scan(lambda s, _: ppo_iteration(s), s.ppo, None, interval))(states)

    def swarm_part(states, keys):
        return jax.vmap(lambda s, k: phase(s.ppo.params["actor"], k)[1])(states, keys)

    t_ppo = best_time(ppo_part, states)
    t_swarm = best_time(swarm_part, states, keys)
    phase_steps = hybrid.swarm_env_steps_per_phase(env, cfg)
    batch = cfg.swarm.num_particles * cfg.swarm.episodes * num_seeds
    raw = raw_env_rate(env, batch)
    swarm_rate = phase_steps * num_seeds / t_swarm
    return {"env": env_name, "seeds": num_seeds, "ppo_s_per_cycle": t_ppo, "swarm_s_per_phase": t_swarm,
            "ppo_env_steps_per_cycle": interval * steps_per_iteration * num_seeds,
            "swarm_env_steps_per_phase": phase_steps * num_seeds, "swarm_batch": batch,
            "swarm_eval_env_steps_per_s": swarm_rate, "raw_env_steps_per_s_at_batch": raw,
            "swarm_fraction_of_raw": swarm_rate / raw}


def main():
    rows = [measure(env, seeds) for env in ENVS for seeds in (1, 8)]
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "bench_hybrid.json").write_text(json.dumps({"device": jax.devices()[0].platform, "rows": rows},
                                                          indent=2) + "\n")
    lines = [f"# AHPSO-PPO cycle cost, Table 1 settings ({jax.devices()[0].platform})", "",
             "| env | seeds | PPO part s (5 it) | swarm phase s | PPO env steps | swarm env steps | "
             "swarm eval steps/s | raw env steps/s at that batch | swarm / raw |", "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['env']} | {r['seeds']} | {r['ppo_s_per_cycle']:.3f} | {r['swarm_s_per_phase']:.3f} | "
                     f"{r['ppo_env_steps_per_cycle']:,} | {r['swarm_env_steps_per_phase']:,} | "
                     f"{r['swarm_eval_env_steps_per_s']:,.0f} | {r['raw_env_steps_per_s_at_batch']:,.0f} | "
                     f"{r['swarm_fraction_of_raw']:.2f} |")
    md = "\n".join(lines) + "\n"
    (RESULTS / "bench_hybrid.md").write_text(md)
    print(md)


if __name__ == "__main__":
    main()
