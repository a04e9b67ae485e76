"""PPO on the harder tasks the adapters open, at their published settings, and what a swarm phase costs there.

    cd experiments && python bench_tasks.py                      # 8 seeds a task, ~15 min on 2 cores
    python bench_tasks.py --tasks gymnax/Acrobot-v1 --seeds 4
    python bench_tasks.py --quick --out DIR                      # tiny budgets, 2 seeds: a smoke run

For each task, with the per-task defaults in `ahpso_jax/configs/<family>/<task>.yaml` (each file
cites the published setting it follows and names where this trainer differs):

- PPO, N seeds vmapped in one program (seeds 0..N-1): the real env steps and train seconds until the
  training return first reaches the task's usual threshold, and until it *stays* there for W PPO
  iterations (`stats.first_sustained`; a seed that never gets there counts its run's last steps and
  seconds, a lower bound, and the share that got there is given); the final deterministic return
  (`eval_episodes` fresh episodes per seed), IQM [95% bootstrap CI] over the seeds; train seconds for
  all N seeds together and the real env steps a second.
- Beside it, a published number for the task (cited; their budgets and settings differ, as said).
- AHPSO-PPO (its defaults: 20 particles, 20 iterations, a phase every 5 PPO iterations) on the same
  task: the particle's dimension (the actor's weights; log-std and observation statistics are left
  out), and per phase its wall seconds (a two-phase run minus the same run with the swarm off, one
  seed, compile excluded), its real env steps and the steps it simulated (episodes run in chunks).

Prints and saves experiments/results/<out>.{md,csv} (the csv per task and seed).
"""

from __future__ import annotations

import argparse
import csv
import datetime
import shutil
import sys
import tempfile
from pathlib import Path

from ahpso_jax import host_devices
import jax
import numpy as np

from ahpso_jax import config, stats
from ahpso_jax.algos.hybrid import split_fixed
from ahpso_jax.run import run_dir as run_dir_lib
from ahpso_jax.run.run_dir import forward_fill
from ahpso_jax.train import run
from common import RESULTS, stamp, stamp_lines, write_csv

PHASES = 2  # swarm phases in the phase-cost run

# The usual thresholds (the issue's; Gymnasium registers 9,100 for MuJoCo's InvertedDoublePendulum) and
# published numbers for the same task. These are citations, not results of this code.
TASKS = {
    "gymnax/Acrobot-v1": (-100.0, [
        "SB3 RL Zoo PPO: -73.5 +/- 18.2 after 1M steps (one run, its tuned setting; rl-baselines3-zoo "
        "benchmark.md, commit 22e3ff2)",
        "gymnax-blines PPO (lr 5e-4): about -80 from ~150k steps on (one run, read off its docs/lcurves.png, "
        "commit 3f029d6)"]),
    "gymnax/Pendulum-v1": (-200.0, [
        "SB3 RL Zoo PPO: -172.2 +/- 104.2 after 100k steps (one run; gSDE exploration and gamma 0.9, "
        "which this trainer does not have/use; benchmark.md, commit 22e3ff2)",
        "gymnax-blines PPO (lr 5e-4): about -200 only at ~1M steps (one run, docs/lcurves.png, commit 3f029d6)"]),
    "gymnax/MountainCarContinuous-v0": (90.0, [
        "SB3 RL Zoo PPO: 88.3 +/- 2.6 after 20k steps (one run; gSDE, tuned, log_std_init -3.29; "
        "benchmark.md, commit 22e3ff2)",
        "gymnax-blines PPO: about 0 over 1M steps, the car learns to stand still (docs/lcurves.png, "
        "commit 3f029d6)"]),
    "brax/inverted_double_pendulum": (9000.0, [
        "Brax's notebook (notebooks/training.ipynb, commit 0b96d05) trains 20M steps and shows a plot; it "
        "prints no number. Brax issue 574 reports that this env's tip height is mis-computed, so it does "
        "not end when the top pole falls (PR 575, open)"]),
}
QUICK = ["total_timesteps=1000", "ppo.num_envs=4", "ppo.num_steps=50", "ppo.num_minibatches=2", "eval_episodes=2"]
QUICK_HYBRID = ["swarm.num_particles=3", "swarm.iterations=2", "swarm.interval=1", "max_episode_steps=50"]


def _load(env: str, overrides: list[str]):
    return config.load([f"env={env}", "seed=0", "progress=false", "checkpoint_every=0"] + overrides)


def _curves(run_dir: Path) -> dict:
    rows = list(csv.DictReader(open(run_dir / "metrics.csv")))
    ids = sorted({r["seed"] for r in rows}, key=int)

    def column(name):
        return np.array([[float(r[name]) if r[name] != "" else np.nan for r in rows if r["seed"] == s] for s in ids]).T

    return {"return": forward_fill(column("return_mean")), "env_steps": column("env_steps"),
            "wall": column("wall_time_s")}


def ppo(env: str, seeds: int, extra: list[str], work: Path, window: int) -> dict:
    """PPO on `env`: per-seed numbers, and the run's totals."""
    cfg = _load(env, ["algo=ppo", f"num_seeds={seeds}"] + extra)
    summary = run(cfg, work / "ppo")
    curves = _curves(work / "ppo")
    threshold = TASKS[env][0]
    n = curves["return"].shape[0]
    out = {"final_return": np.array(summary["final_return"])}
    for name, w in (("first", 1), (f"stay{window}", window)):
        i = stats.first_sustained(curves["return"], threshold, w)
        last = np.where(i >= 0, i, n - 1)
        out[f"reached_{name}"] = (i >= 0).astype(float)
        out[f"env_steps_{name}"] = curves["env_steps"][last, np.arange(seeds)]
        out[f"s_{name}"] = curves["wall"][last, np.arange(seeds)]
    return {"per_seed": out, "train_s": summary["train_time_s"], "compile_s": summary["compile_time_s"],
            "steps_per_s": summary["env_steps_per_s"], "iterations": summary["iterations"],
            "total_timesteps": cfg.total_timesteps, "num_envs": cfg.ppo.num_envs, "num_steps": cfg.ppo.num_steps}


def phase_cost(env: str, extra: list[str], work: Path) -> dict:
    """One seed of AHPSO-PPO for PHASES cycles, against the same run with the swarm off."""
    hybrid_cfg = ["algo=ahpso_ppo", "swarm.scale=absolute"]  # the committed results' parameter units
    cfg = _load(env, hybrid_cfg + extra)
    budget = [f"total_timesteps={PHASES * cfg.swarm.interval * cfg.ppo.num_envs * cfg.ppo.num_steps}"]
    hybrid = run(_load(env, hybrid_cfg + extra + budget), work / "hybrid")
    off = run(_load(env, hybrid_cfg + ["swarm.iterations=0"] + extra + budget), work / "off")
    actor = run_dir_lib.load_params(work / "hybrid" / run_dir_lib.PARAMS_FILE)["actor"]
    weights, _ = split_fixed(jax.tree.map(lambda x: x[0] if cfg.num_seeds > 1 else x, actor))
    phases = hybrid["swarm_phases"]
    swarm_real = hybrid["env_steps_swarm_total"]
    simulated = hybrid["env_steps_simulated_total"] - hybrid["env_steps_ppo_total"]
    return {"dimension": int(sum(x.size for x in jax.tree.leaves(weights))), "phases": phases,
            "particles": cfg.swarm.num_particles, "iterations": cfg.swarm.iterations,
            "s_per_phase": (hybrid["train_time_s"] - off["train_time_s"]) / phases,
            "real_per_phase": swarm_real / phases, "simulated_per_phase": simulated / phases,
            "ppo_iteration_s": off["train_time_s"] / (PHASES * cfg.swarm.interval),
            "ppo_iteration_steps": cfg.ppo.num_envs * cfg.ppo.num_steps}


def fmt(triple, digits=0) -> str:
    point, lo, hi = (float(x) for x in triple)
    return f"{point:,.{digits}f} [{lo:,.{digits}f}, {hi:,.{digits}f}]"


def write(out: Path, results: dict, seeds: int, window: int, command: str, st: dict) -> str:
    """The table (returned and written, stamped with `st`) and the per-seed CSV."""
    date = datetime.date.today().isoformat()
    lines = [f"# PPO on the harder tasks, and a swarm phase's cost there ({seeds} seeds)", "",
             f"`{command}`, jax {jax.__version__}, {jax.devices()[0].platform} "
             f"({len(jax.devices())} host devices), {date}. Per-task settings: `ahpso_jax/configs/<family>/<task>.yaml`.",
             "Steps and seconds to the threshold: IQM [95% CI] over the seeds; a seed that never reaches it counts "
             "its run's last steps and seconds (a lower bound), and `reached` says how many did.", "",
             f"| task | threshold | budget (steps/seed) | final return | reached first | env steps, first | "
             f"reached, stays {window} | env steps, stays {window} | s, stays {window} | train s (all seeds) "
             f"| env steps/s |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for env, r in results.items():
        p, x = r["ppo"], r["ppo"]["per_seed"]
        stay = f"stay{window}"
        lines.append(
            f"| {env} | {TASKS[env][0]:g} | {p['total_timesteps']:,} | {fmt(stats.iqm_ci(x['final_return']), 1)} "
            f"| {int(x['reached_first'].sum())}/{seeds} | {fmt(stats.iqm_ci(x['env_steps_first']))} "
            f"| {int(x[f'reached_{stay}'].sum())}/{seeds} | {fmt(stats.iqm_ci(x[f'env_steps_{stay}']))} "
            f"| {fmt(stats.iqm_ci(x[f's_{stay}']), 1)} | {p['train_s']:.1f} | {p['steps_per_s']:,.0f} |")
    lines += ["", "Published numbers for the same tasks (their settings and budgets differ as said):", ""]
    for env in results:
        lines += [f"- **{env}**: " + "; ".join(TASKS[env][1]) + "."]
    lines += ["", "AHPSO-PPO's phase on each task (its defaults; one seed, two phases from PPO's initial actor, "
              "seconds = the run minus the same run with the swarm off):", "",
              "| task | particle dimension | particles x iterations | s per phase | real env steps per phase "
              "| simulated per phase | PPO iteration: s, env steps | phase / PPO iteration, in real steps |",
              "|---|---|---|---|---|---|---|---|"]
    for env, r in results.items():
        h = r["phase"]
        lines.append(f"| {env} | {h['dimension']:,} | {h['particles']} x {h['iterations']} | {h['s_per_phase']:.2f} "
                     f"| {h['real_per_phase']:,.0f} | {h['simulated_per_phase']:,.0f} "
                     f"| {h['ppo_iteration_s']:.2f}, {h['ppo_iteration_steps']:,} "
                     f"| {h['real_per_phase'] / h['ppo_iteration_steps']:.1f}x |")
    text = "\n".join(lines) + "\n"
    out.with_suffix(".md").write_text(stamp_lines(st) + text)
    keys = list(next(iter(results.values()))["ppo"]["per_seed"])
    write_csv(out.with_suffix(".csv"), ["task", "seed"] + keys,
              ([env, s] + [float(r["ppo"]["per_seed"][k][s]) for k in keys]
               for env, r in results.items() for s in range(seeds)), st)
    return text


def main(argv=None):
    host_devices.split_cpu()  # one host device per core, before JAX starts
    st = stamp()  # the code as it is when the run starts
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tasks", default=",".join(TASKS), help="comma-separated, from: " + ", ".join(TASKS))
    ap.add_argument("--seeds", type=int, default=8)
    ap.add_argument("--window", type=int, default=5, help="PPO iterations the return must stay above the threshold")
    ap.add_argument("--quick", action="store_true", help="tiny budgets, 2 seeds: checks the script runs")
    ap.add_argument("--out", default="bench_tasks", help="results/<out>.{md,csv}")
    args = ap.parse_args(argv)
    tasks = args.tasks.split(",")
    unknown = [t for t in tasks if t not in TASKS]
    if unknown:
        ap.error(f"--tasks {','.join(unknown)}: not benchmarked here; valid: {', '.join(TASKS)}")
    seeds = 2 if args.quick else args.seeds
    extra = QUICK if args.quick else []
    out = RESULTS / args.out if "/" not in args.out else Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    results = {}
    work = Path(tempfile.mkdtemp(prefix="bench_tasks_"))
    try:
        for env in tasks:
            print(f"{env}: PPO, {seeds} seeds ...", flush=True)
            results[env] = {"ppo": ppo(env, seeds, extra, work / env.replace("/", "-"), args.window)}
            print(f"{env}: AHPSO-PPO's phase cost ...", flush=True)
            results[env]["phase"] = phase_cost(env, extra + (QUICK_HYBRID if args.quick else []),
                                               work / env.replace("/", "-"))
    finally:
        shutil.rmtree(work, ignore_errors=True)
    command = " ".join(["cd experiments && python bench_tasks.py"] + (sys.argv[1:] if argv is None else argv))
    print(write(out, results, seeds, args.window, command, st))


if __name__ == "__main__":
    main()
