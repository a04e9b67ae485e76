"""DDPG beside PPO: env steps and wall-clock to the thresholds, 1 and 8 seeds.

    python experiments/bench_ddpg.py

Same measurement as bench_ppo.py (one compiled program per run, time from the
progress callbacks): first iteration whose mean training return across seeds
reaches 450 on `inverted_pendulum` / 475 on `cartpole`. Saves
experiments/results/bench_ddpg.{json,md}.
"""

from __future__ import annotations

import json
from pathlib import Path

from bench_ppo import first_pass, time_training

RESULTS = Path(__file__).parent / "results"
RUNS = [  # (env, threshold, DDPG's budget, seed counts)
    ("inverted_pendulum", 450, ["total_timesteps=40000"], (1, 8)),
    ("cartpole", 475, ["total_timesteps=60000"], (1, 8)),
]


def main():
    rows = []
    for env, threshold, extra, seed_counts in RUNS:
        for algo in ("ppo", "ddpg"):
            for seeds in seed_counts:
                overrides = [f"env={env}", f"algo={algo}", f"num_seeds={seeds}"] + (extra if algo == "ddpg" else [])
                res = time_training(overrides)
                steps, seconds = first_pass(res, threshold)
                rows.append({"env": env, "algo": algo, "seeds": seeds, "threshold": threshold,
                             "env_steps_to_threshold": steps, "train_s_to_threshold": seconds,
                             "compile_s": res["compile_s"], "train_s": res["train_s"],
                             "env_steps_per_seed": res["env_steps_per_seed"], "final_return": res["final_return"]})
                print(rows[-1], flush=True)
                RESULTS.mkdir(exist_ok=True)
                (RESULTS / "bench_ddpg.json").write_text(json.dumps(rows, indent=2) + "\n")  # as it goes
    fmt = lambda x: "not reached" if x is None else (f"{x:,.0f}" if x >= 100 else f"{x:.2f}")
    lines = ["# DDPG beside PPO (mean training return across seeds; time = training seconds after compile)", "",
             "| env | algo | seeds | threshold | env steps to it | train s to it | compile s | train s (whole run) | final return |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        fr = ", ".join(f"{x:.0f}" for x in r["final_return"])
        lines.append(f"| {r['env']} | {r['algo']} | {r['seeds']} | {r['threshold']} | {fmt(r['env_steps_to_threshold'])} | "
                     f"{fmt(r['train_s_to_threshold'])} | {r['compile_s']:.1f} | {r['train_s']:.1f} | {fr} |")
    md = "\n".join(lines) + "\n"
    (RESULTS / "bench_ddpg.md").write_text(md)
    print(md)


if __name__ == "__main__":
    main()
