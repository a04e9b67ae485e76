"""Brax tasks: a rollout's reset states drawn per step against one pool per rollout (`Env.reset_pool`).

    python experiments/lab/bench_brax_resets.py            # brax/inverted_pendulum and brax/reacher, mjx
    python experiments/lab/bench_brax_resets.py --envs brax/inverted_pendulum --iterations 5

For each task, PPO's iteration (rollout of `ppo.num_envs x ppo.num_steps` steps and the update) is
compiled twice: with one fresh start state per env per step (the design of the small-state tasks:
`num_steps x num_envs` reset states drawn before the scan) and with one per env per rollout (the
pool the Brax adapter ships). Reported: the bytes of the drawn reset states, XLA's temporary
memory for the program (`memory_analysis`), compile time, and the fastest of REPEATS timed runs of
`--iterations` iterations. Saves experiments/results/bench_brax_resets.{json,md}.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # experiments/: common.py, bench_ppo.py
from common import RESULTS, stamp, write_json, write_md  # noqa: E402

import argparse
import dataclasses
import datetime
import time

import jax
import numpy as np

from ahpso_jax import config, host_devices, training
from ahpso_jax.algos import ppo
from ahpso_jax.training import compiler_options

REPEATS = 3


def measure(name: str, pool: bool, iterations: int, args: list[str]) -> dict:
    cfg = config.load([f"env={name}", "algo=ppo", *args])
    env = dataclasses.replace(training.make_env(cfg), reset_pool=pool)
    init, iteration = ppo.make_ppo(env, cfg, iterations)
    state = jax.jit(init)(jax.random.PRNGKey(0))

    def run(state):
        return jax.lax.scan(lambda s, _: iteration(s), state, None, iterations)

    t0 = time.perf_counter()
    compiled = jax.jit(run).lower(state).compile(compiler_options())
    compile_s = time.perf_counter() - t0
    times = []
    for _ in range(REPEATS):
        t0 = time.perf_counter()
        _, metrics = jax.block_until_ready(compiled(state))
        times.append(time.perf_counter() - t0)
    one = jax.eval_shape(env.reset, jax.random.PRNGKey(0))
    state_bytes = sum(np.prod(x.shape) * x.dtype.itemsize for x in jax.tree.leaves(one))
    drawn = cfg.ppo.num_envs * (1 if pool else cfg.ppo.num_steps)
    memory = compiled.memory_analysis()
    steps = iterations * cfg.ppo.num_envs * cfg.ppo.num_steps
    return {"env": name, "resets": "pool (one per env per rollout)" if pool else "per step",
            "reset_state_bytes": int(state_bytes), "reset_bytes_drawn": int(state_bytes * drawn),
            "temp_bytes": int(getattr(memory, "temp_size_in_bytes", -1)) if memory is not None else -1,
            "compile_s": round(compile_s, 2), "run_s": round(min(times), 3),
            "steps_per_s": round(steps / min(times)),
            "final_return": float(np.nanmean(np.asarray(metrics["return_mean"])[-3:]))}


def main():
    s = stamp()  # the code as it is when the run starts
    parser = argparse.ArgumentParser()
    parser.add_argument("--envs", default="brax/inverted_pendulum,brax/reacher")
    parser.add_argument("--iterations", type=int, default=10)
    parser.add_argument("--num-envs", type=int, default=16)
    parser.add_argument("--num-steps", type=int, default=128)
    a = parser.parse_args()
    host_devices.split_cpu()
    args = [f"ppo.num_envs={a.num_envs}", f"ppo.num_steps={a.num_steps}", "ppo.num_minibatches=4",
            f"total_timesteps={a.iterations * a.num_envs * a.num_steps}"]
    rows = [measure(name, pool, a.iterations, args) for name in a.envs.split(",") for pool in (False, True)]
    meta = {"jax": jax.__version__, "device": jax.devices()[0].device_kind, "date": datetime.date.today().isoformat(),
            "command": "python experiments/lab/bench_brax_resets.py " + " ".join(
                f"--{k.replace('_', '-')} {v}" for k, v in vars(a).items()), "ppo": args}
    write_json(RESULTS / "bench_brax_resets.json", {"meta": meta, "rows": rows}, s)
    head = "| env | resets | one reset state | reset states drawn | XLA temp | compile | run | steps/s |\n|---|---|---|---|---|---|---|---|\n"
    body = "".join(f"| {r['env']} | {r['resets']} | {r['reset_state_bytes'] / 1024:.1f} KiB | "
                   f"{r['reset_bytes_drawn'] / 2**20:.2f} MiB | {r['temp_bytes'] / 2**20:.1f} MiB | {r['compile_s']} s | "
                   f"{r['run_s']} s | {r['steps_per_s']:,} |\n" for r in rows)
    text = (f"{meta['command']}\n\njax {meta['jax']}, {meta['device']}, {meta['date']}; PPO, {a.iterations} iterations "
            f"of {a.num_envs} envs x {a.num_steps} steps, fastest of {REPEATS} runs\n\n" + head + body)
    write_md(RESULTS / "bench_brax_resets.md", text, s)


if __name__ == "__main__":
    main()
