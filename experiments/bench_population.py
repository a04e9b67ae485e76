"""What the population step costs: algo=pbt_ppo against the same learners trained as a plain sweep.

    cd experiments && python bench_population.py             # 7 rounds, interleaved (~4 min)
    cd experiments && python bench_population.py --rounds 3

Cartpole at PPO's defaults there. Two populations of 8 members (`num_seeds=2`, sharded over the
host devices, one per core, as the CLI shards seeds), `population.interval=10`, 204,800 env steps a
member; against them the plain sweep of the same 16 learners: `algo=ppo`, 8 learning rates x 2
seeds, the same steps each. The methods: `random` (the members trained, no step: the population's
layout alone), `select` (exploit only), `pbt` and `ahpso` (exploit and explore). Each config is
the run as one compiled program (`training.make_train(cfg).train`, compiled at the CLI's options);
a round calls every program once, in turn, and the table gives each one's median over the rounds
(the CLI's own `train_time_s` adds the host's work between chunk calls, the same for every config).

Saves experiments/results/bench_population.{md,json}.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time

from ahpso_jax import host_devices

host_devices.split_cpu(2)  # before jax starts: one device per core, as the CLI runs two rows

import jax  # noqa: E402

from ahpso_jax import config, training  # noqa: E402
from common import RESULTS, stamp, write_json, write_md  # noqa: E402

MEMBERS, STEPS_PER_MEMBER = 8, 204_800
COMMON = ["env=cartpole", "num_seeds=2", "progress=false", "eval_episodes=2"]
POPULATION = ["algo=pbt_ppo", f"population.size={MEMBERS}", "population.interval=10",
              f"total_timesteps={MEMBERS * STEPS_PER_MEMBER}"]
LRS = "[" + ",".join(f"{x:.3g}" for x in (1e-4, 2e-4, 3e-4, 5e-4, 7e-4, 1e-3, 2e-3, 3e-3)) + "]"
CONFIGS = {
    "sweep (algo=ppo, 8 lr x 2 seeds)": ["algo=ppo", f"total_timesteps={STEPS_PER_MEMBER}", f"sweep.ppo.lr={LRS}"],
    **{f"pbt_ppo method={m}": POPULATION + [f"population.method={m}"] for m in ("random", "select", "pbt", "ahpso")},
}


def program(args: list[str]):
    """(the compiled whole run, its keys, its real env steps) of one config."""
    cfg = config.load(COMMON + args)
    trainer = training.make_train(cfg)
    keys = training.seed_keys(cfg)
    steps = trainer.num_iterations * trainer.steps_per_iteration * trainer.num_rows
    return jax.jit(trainer.train).lower(keys).compile(training.compiler_options()), keys, steps


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=7)
    args = parser.parse_args()
    s = stamp()
    programs = {name: program(overrides) for name, overrides in CONFIGS.items()}
    times: dict[str, list] = {name: [] for name in CONFIGS}
    steps = {name: p[2] for name, p in programs.items()}
    for r in range(args.rounds):
        for name, (run, keys, _) in programs.items():
            t = time.perf_counter()
            jax.block_until_ready(run(keys))
            times[name].append(round(time.perf_counter() - t, 3))
            print(f"round {r + 1}: {name}: {times[name][-1]:.2f} s", file=sys.stderr)
    base = statistics.median(times["pbt_ppo method=random"])
    sweep = statistics.median(times["sweep (algo=ppo, 8 lr x 2 seeds)"])
    lines = ["| run | real env steps | train s (median) | each round | vs the sweep | vs method=random |",
             "|---|---|---|---|---|---|"]
    for name in CONFIGS:
        t = statistics.median(times[name])
        lines.append(f"| {name} | {steps[name]:,} | {t:.2f} | {', '.join(f'{x:.2f}' for x in times[name])} | "
                     f"{t / sweep:.2f}x | {t / base:.2f}x |")
    text = (f"# The population step's cost (cartpole, 2 x {MEMBERS} learners, {STEPS_PER_MEMBER:,} steps each)\n\n"
            "`cd experiments && python bench_population.py` (its docstring has the set-up). Train time: one call "
            "of the whole run's compiled program, the median of the rounds, the configs interleaved.\n\n"
            + "\n".join(lines) + "\n")
    write_md(RESULTS / "bench_population.md", text, s)
    write_json(RESULTS / "bench_population.json", {"train_time_s": times, "env_steps_total": steps}, s)


if __name__ == "__main__":
    main()
