"""What a swarm phase costs, on a fresh actor and on a solved one, before and after early stopping.

    python experiments/lab/bench_hybrid.py        # ~10 minutes on 2 cores

For `cartpole` and `inverted_pendulum`, Table 1 settings (20 particles, 20
iterations, 1 episode per fitness evaluation, episodes of up to 500 steps):

- the wall seconds of one swarm phase (best of 3, after compile) from a fresh
  actor (PPO's initialisation: short episodes, at least at first) and from a
  solved one (PPO trained with the env's defaults: every episode runs 500
  steps), for
  - `fixed`: episodes simulated for all 500 steps (`chunk_steps=500`: one
    masked scan, the evaluation before early stopping),
  - `early stop`: the shipped evaluation (chunks of the env's
    `evaluation.chunk_steps_for`: 10 steps on MJX; on gymnax cartpole one
    chunk of 500, where shorter ones did not pay: see the chunk sweep),
  - `+ critic update`, `+ verified` (10 fresh episodes each for gbest and
    the PPO actor) and `both`: what verified acceptance and the critic's episodes cost;
- the phase's real env steps (each episode up to its end) and simulated ones;
- the fresh / solved time ratio;
- the same phases for 8 seeds at once, seeds vmapped and sharded over the
  cores as in training (seconds per phase for all 8);
- a sweep of the chunk size, 1 and 8 seeds, which chose the chunk sizes.

Prints and saves experiments/results/bench_hybrid.{json,md}.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # experiments/: common.py, bench_ppo.py
from common import RESULTS, stamp, write_json, write_md  # noqa: E402

import time

from ahpso_jax import host_devices

host_devices.split_cpu()

import jax  # noqa: E402
import numpy as np  # noqa: E402

from ahpso_jax import config, training  # noqa: E402
from ahpso_jax.algos import hybrid  # noqa: E402
from ahpso_jax.train import compiler_options  # noqa: E402

ENVS = ("cartpole", "inverted_pendulum")
VARIANTS = {  # name: (overrides, chunk_steps; None = the env's, evaluation.CHUNK_STEPS_BY_ENV)
    "fixed": (["swarm.critic_update=false"], 500),
    "early stop": (["swarm.critic_update=false"], None),
    "+ critic update": (["swarm.critic_update=true"], None),
    "+ verified": (["swarm.critic_update=false", "swarm.accept=verified"], None),
    "both": (["swarm.critic_update=true", "swarm.accept=verified"], None),
}
CHUNKS = (5, 10, 25, 100, 500)  # 500: one chunk, the fixed-length scan


def best_time(compiled, *args, reps=3):
    out = jax.block_until_ready(compiled(*args))
    times = []
    for _ in range(reps):
        t0 = time.perf_counter()
        jax.block_until_ready(compiled(*args))
        times.append(time.perf_counter() - t0)
    return min(times), out


def actors(env_name: str):
    """{"fresh": params, "solved": params} ({"actor", "critic"}) and the PPO run's final return."""
    cfg = config.load([f"env={env_name}", "algo=ppo", "progress=false"])
    trainer = training.make_train(cfg)
    state, _, final = jax.jit(trainer.train)(training.seed_keys(cfg))
    solved = jax.tree.map(lambda x: x[0], trainer.params_of(state))
    hcfg = config.load([f"env={env_name}", "algo=ahpso_ppo"])
    init, _, _ = hybrid.make_hybrid(training.make_env(hcfg), hcfg, 10)
    start = init(jax.random.PRNGKey(0))
    return {"fresh": start.ppo.params, "solved": solved}, start.critic_opt_state, float(np.mean(final))


def phase_program(env_name: str, overrides: list[str], chunk: int, num_seeds: int):
    """A compiled `(params, opt_state, keys) -> metrics` for `num_seeds` phases side by side."""
    cfg = config.load([f"env={env_name}", "algo=ahpso_ppo"] + overrides)
    _, _, phase = hybrid.make_hybrid(training.make_env(cfg), cfg, 10, chunk_steps=chunk)
    keys = training.shard_seeds(jax.random.split(jax.random.PRNGKey(1), num_seeds))
    if num_seeds == 1:
        fn = lambda p, o, k: phase(p, o, k[0]).metrics
    else:
        fn = lambda p, o, k: jax.vmap(lambda key: phase(p, o, key).metrics)(k)
    return fn, keys


def measure(env_name, params, opt_state, overrides, chunk, num_seeds=1):
    fn, keys = phase_program(env_name, overrides, chunk, num_seeds)
    compiled = jax.jit(fn).lower(params["fresh"], opt_state, keys).compile(compiler_options())
    row = {}
    for label, p in params.items():
        seconds, metrics = best_time(compiled, p, opt_state, keys)
        row[label] = {"s": seconds, "env_steps": int(np.sum(metrics["env_steps_swarm_phase"])),
                      "env_steps_simulated": int(np.sum(metrics["env_steps_swarm_simulated_phase"])),
                      "gain": float(np.mean(metrics["swarm_gain"]))}
    row["fresh_over_solved"] = row["fresh"]["s"] / row["solved"]["s"]
    return row


def main():
    s = stamp()  # the code as it is when the run starts
    results = {"device": jax.devices()[0].platform, "cores_as_devices": len(jax.devices()), "envs": {}}
    lines = [f"# A swarm phase's cost, Table 1 settings ({results['device']}, {len(jax.devices())} devices)", ""]
    for env_name in ENVS:
        params, opt_state, solved_return = actors(env_name)
        res = {"solved_actor_final_return": solved_return, "variants": {}, "chunks": {}, "seeds8": {}}
        for name, (overrides, chunk) in VARIANTS.items():
            res["variants"][name] = measure(env_name, params, opt_state, overrides, chunk)
            print(env_name, name, res["variants"][name], flush=True)
        for chunk in CHUNKS:
            res["chunks"][chunk] = {seeds: measure(env_name, params, opt_state, ["swarm.critic_update=false"], chunk,
                                                   num_seeds=seeds) for seeds in (1, 8)}
            print(env_name, "chunk", chunk, res["chunks"][chunk], flush=True)
        for name in ("fixed", "early stop", "both"):
            overrides, chunk = VARIANTS[name]
            res["seeds8"][name] = measure(env_name, params, opt_state, overrides, chunk, num_seeds=8)
            print(env_name, "8 seeds", name, res["seeds8"][name], flush=True)
        results["envs"][env_name] = res

        lines += [f"## {env_name} (solved actor: PPO defaults, final deterministic return {solved_return:.0f})", "",
                  "| phase, 1 seed | fresh actor s | solved actor s | fresh / solved | real env steps fresh, solved "
                  "| simulated env steps fresh, solved |", "|---|---|---|---|---|---|"]
        for name, r in res["variants"].items():
            f, s = r["fresh"], r["solved"]
            lines.append(f"| {name} | {f['s']:.3f} | {s['s']:.3f} | {r['fresh_over_solved']:.0%} | "
                         f"{f['env_steps']:,}, {s['env_steps']:,} | {f['env_steps_simulated']:,}, "
                         f"{s['env_steps_simulated']:,} |")
        lines += ["", "| chunk steps (early stop) | 1 seed: fresh s | solved s | 8 seeds: fresh s | solved s |",
                  "|---|---|---|---|---|"]
        for chunk, r in res["chunks"].items():
            lines.append(f"| {chunk} | {r[1]['fresh']['s']:.3f} | {r[1]['solved']['s']:.3f} | "
                         f"{r[8]['fresh']['s']:.3f} | {r[8]['solved']['s']:.3f} |")
        lines += ["", "| 8 seeds at once (sharded) | fresh s | solved s | per seed, solved |", "|---|---|---|---|"]
        for name, r in res["seeds8"].items():
            lines.append(f"| {name} | {r['fresh']['s']:.3f} | {r['solved']['s']:.3f} | {r['solved']['s'] / 8:.3f} |")
        lines.append("")
    write_json(RESULTS / "bench_hybrid.json", results, s)
    md = "\n".join(lines)
    write_md(RESULTS / "bench_hybrid.md", md, s)


if __name__ == "__main__":
    main()
