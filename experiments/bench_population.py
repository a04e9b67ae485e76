"""What the population step costs: algo=pbt_ppo against the same learners trained as a plain sweep.

    cd experiments && python bench_population.py             # 3 rounds, interleaved (~8 min)
    cd experiments && python bench_population.py --rounds 1

Each run is a whole `python -m ahpso_jax.train` process (`checkpoint_every=0`, no progress bar) on
cartpole at PPO's defaults there, timed by its own `summary.json` (`train_time_s`: the chunk calls,
after compile). Two populations of 8 members (`num_seeds=2`, sharded over the host devices as the
CLI shards seeds), `population.interval=10`, 204,800 env steps a member; against them the plain
sweep of the same 16 learners: `algo=ppo`, 8 learning rates x 2 seeds, the same steps each. The
methods: `random` (the members trained, no step: a vmapped sweep in the population's layout),
`select` (exploit only), `pbt` and `ahpso` (exploit and explore). Rounds run every config once, in
turn; the table gives each config's median over rounds.

Saves experiments/results/bench_population.{md,json}.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

from common import RESULTS, stamp, write_json, write_md

MEMBERS, STEPS_PER_MEMBER = 8, 204_800
COMMON = ["env=cartpole", "num_seeds=2", "checkpoint_every=0", "progress=false", "eval_episodes=2"]
POPULATION = ["algo=pbt_ppo", f"population.size={MEMBERS}", "population.interval=10",
              f"total_timesteps={MEMBERS * STEPS_PER_MEMBER}"]
LRS = "[" + ",".join(f"{x:.3g}" for x in (1e-4, 2e-4, 3e-4, 5e-4, 7e-4, 1e-3, 2e-3, 3e-3)) + "]"
CONFIGS = {
    "sweep (algo=ppo, 8 lr x 2 seeds)": ["algo=ppo", f"total_timesteps={STEPS_PER_MEMBER}", f"sweep.ppo.lr={LRS}"],
    **{f"pbt_ppo method={m}": POPULATION + [f"population.method={m}"] for m in ("random", "select", "pbt", "ahpso")},
}


def run(args: list[str]) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        out = subprocess.run([sys.executable, "-m", "ahpso_jax.train", *COMMON, *args, f"run_dir={tmp}/run"],
                             capture_output=True, text=True, timeout=900)
        if out.returncode:
            raise SystemExit(f"{' '.join(args)} failed: {out.stderr[-2000:]}")
        return json.loads((Path(tmp) / "run" / "summary.json").read_text())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=3)
    args = parser.parse_args()
    s = stamp()
    times: dict[str, list] = {name: [] for name in CONFIGS}
    steps: dict[str, int] = {}
    for r in range(args.rounds):
        for name, overrides in CONFIGS.items():
            summary = run(overrides)
            times[name].append(summary["train_time_s"])
            steps[name] = summary["env_steps_total"]
            print(f"round {r + 1}: {name}: train {summary['train_time_s']:.2f} s, compile "
                  f"{summary['compile_time_s']:.1f} s", file=sys.stderr)
    base = statistics.median(times["pbt_ppo method=random"])
    sweep = statistics.median(times["sweep (algo=ppo, 8 lr x 2 seeds)"])
    lines = ["| run | real env steps | train s (median) | each round | vs the sweep | vs method=random |",
             "|---|---|---|---|---|---|"]
    for name in CONFIGS:
        t = statistics.median(times[name])
        lines.append(f"| {name} | {steps[name]:,} | {t:.2f} | {', '.join(f'{x:.2f}' for x in times[name])} | "
                     f"{t / sweep:.2f}x | {t / base:.2f}x |")
    text = (f"# The population step's cost (cartpole, 2 x {MEMBERS} learners, {STEPS_PER_MEMBER:,} steps each)\n\n"
            "`cd experiments && python bench_population.py` (its docstring has the set-up). Train time is the "
            "run's own `train_time_s` (after compile), the median of the rounds, the configs interleaved.\n\n"
            + "\n".join(lines) + "\n")
    write_md(RESULTS / "bench_population.md", text, s)
    write_json(RESULTS / "bench_population.json", {"train_time_s": times, "env_steps_total": steps}, s)


if __name__ == "__main__":
    main()
