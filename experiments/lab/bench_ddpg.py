"""DDPG beside PPO at equal budgets: env steps and wall-clock to the thresholds, 1 and 8 seeds.

    python experiments/lab/bench_ddpg.py        # ~4 minutes on 2 cores

Both algorithms get the same env steps per seed on each env: PPO's default
budget (cartpole 150k, inverted_pendulum 300k), `ddpg.*` defaults (on cartpole
the tuned exploration of `configs/cartpole.yaml`, from
`tune_ddpg_cartpole.py` on seeds 100-103; the seeds here are 0-7). Same
measurement as bench_ppo.py (one compiled program per run, time from the
progress callbacks): the first iteration whose mean training return across
seeds reaches 450 on `inverted_pendulum` / 475 on `cartpole`; the final
deterministic return of each seed; and, for equal wall-clock, the mean
training return each algorithm had when PPO's run ended (PPO's whole-run
training seconds for that env and seed count). Saves
experiments/results/bench_ddpg.{json,md}.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # experiments/: common.py, bench_ppo.py
from common import RESULTS, stamp, write_json, write_md  # noqa: E402

import numpy as np

from ahpso_jax.run.run_dir import forward_fill
from bench_ppo import first_pass, time_training

RUNS = [("inverted_pendulum", 450, 300_000), ("cartpole", 475, 150_000)]  # (env, threshold, env steps per seed)
SEEDS = (1, 8)


def return_at(result: dict, seconds: float) -> float:
    """Mean training return across seeds at the last progress report no later than `seconds` after the start."""
    filled = forward_fill(result["return_mean"])
    mean = np.nanmean(filled, axis=1)
    reached = [i for i, t in result["report_times"].items() if t - result["start"] <= seconds]
    return float(mean[max(reached)]) if reached else float("nan")


def main():
    s = stamp()  # the code as it is when the run starts
    rows = []
    for env, threshold, budget in RUNS:
        for seeds in SEEDS:
            results = {algo: time_training([f"env={env}", f"algo={algo}", f"num_seeds={seeds}",
                                            f"total_timesteps={budget}"]) for algo in ("ppo", "ddpg")}
            ppo_seconds = results["ppo"]["train_s"]
            for algo, res in results.items():
                steps, seconds = first_pass(res, threshold)
                rows.append({"env": env, "algo": algo, "seeds": seeds, "threshold": threshold,
                             "env_steps_per_seed": res["env_steps_per_seed"], "env_steps_to_threshold": steps,
                             "train_s_to_threshold": seconds, "compile_s": res["compile_s"], "train_s": res["train_s"],
                             "return_at_ppo_wall_clock": return_at(res, ppo_seconds),
                             "final_return": res["final_return"]})
                print(rows[-1], flush=True)
    write_json(RESULTS / "bench_ddpg.json", {"rows": rows}, s)
    fmt = lambda x: "not reached" if x is None else (f"{x:,.0f}" if x >= 100 else f"{x:.2f}")
    lines = ["# DDPG beside PPO at equal env steps (mean training return across seeds; time = training seconds "
             "after compile)", "",
             "| env | algo | seeds | env steps / seed | threshold | env steps to it | train s to it | "
             "training return when PPO's run ended | train s (whole run) | final return (deterministic, per seed) |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        fr = ", ".join(f"{x:.0f}" for x in r["final_return"])
        lines.append(f"| {r['env']} | {r['algo']} | {r['seeds']} | {r['env_steps_per_seed']:,} | {r['threshold']} | "
                     f"{fmt(r['env_steps_to_threshold'])} | {fmt(r['train_s_to_threshold'])} | "
                     f"{r['return_at_ppo_wall_clock']:.0f} | {r['train_s']:.1f} | {fr} |")
    md = "\n".join(lines) + "\n"
    write_md(RESULTS / "bench_ddpg.md", md, s)


if __name__ == "__main__":
    main()
