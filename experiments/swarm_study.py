"""Where does the swarm help? AHPSO-PPO's variants against PPO at equal real env steps, on five tasks.

    cd experiments && python swarm_study.py                          # the screen: 8 seeds, ~45 min on 2 cores
    python swarm_study.py --seeds 16 --variants ppo,lean --out swarm_study_confirm   # a confirmation
    python swarm_study.py --quick --out DIR                          # tiny budgets, 2 seeds: a smoke run

Each task trains with its shipped defaults (`ahpso_jax/configs/`), every variant on the same seeds
(0..N-1, vmapped in one program a run), with deterministic evaluations on fresh episodes every
`EVAL_EVERY` PPO iterations. The variants (`VARIANTS`) are PPO, AHPSO-PPO's defaults (Table 1: 20
particles x 20 iterations every 5 PPO iterations) with the swarm in parameter units
(`swarm.scale=absolute`, as the committed studies ran them) and as shipped (`ahpso_layer`: layer
units), and cheaper swarms built from the budget keys (`swarm.num_particles`, `iterations`,
`interval`, `patience`, `skip_above`) and `swarm.reuse`, in parameter units (the `_layer` variants:
the same in layer units; the control, `reuse_no_search`, never moves its particles, so it has no
units).

The budget B is PPO's own run (the task's `total_timesteps`), in *real* env steps, the swarm's
included: PPO's whole run, its `total_timesteps` rounded down to whole iterations. A hybrid run is
given B PPO steps too, so its real steps pass B; where the swarm's phases alone could take it past
`MAX_OVERSPEND` x B, it is given fewer cycles: enough for `SPARE` x B real steps at the phases' upper
bound (every episode to the time limit), and one more. Where a seed still ends short of B (phases
more than `SPARE` x cheaper than that bound, e.g. stopped at the task's maximum return), the run is
trained again with the cycles its measured cost needs (`train_hybrid`); where even B's PPO steps do
not reach B real steps, the table says how many seeds had no number.

Per task and variant, over the seeds (IQM [95% bootstrap CI], `ahpso_jax.stats`):
- the training return at B/4, B/2 and B real env steps (the mean of the last 5 iterations within
  the budget), and paired against PPO on the same seeds, P(variant > PPO) [95% CI];
- the deterministic evaluation return at B (the last evaluation within it), paired the same way;
- the return averaged over every env step up to B (the area under the curve per step);
- the return at PPO's own train seconds (all seeds together, one program; a run that ended sooner
  counts its end), paired the same way;
- the train seconds per million real env steps, and the real env steps a phase took.

Writes experiments/results/<out>/: `table.md`, `per_seed.csv` (every number the table is computed
from), `curves.png` (IQM training return against real env steps, per task).
"""

from __future__ import annotations

import argparse
import datetime
import json
import math
import shutil
import sys
import tempfile
from pathlib import Path

import jax
import numpy as np

from ahpso_jax import config, host_devices, stats, training
from ahpso_jax.run import run_dir as run_dir_lib
from ahpso_jax.run.run_dir import forward_fill
from common import RESULTS, png_metadata, stamp, stamp_lines, write_csv
from reproduce import fmt, read_curves, run_config, train

# task: the usual threshold (as in reproduce.py and bench_tasks.py)
TASKS = {"cartpole": 475.0, "inverted_pendulum": 450.0, "gymnax/Pendulum-v1": -200.0, "gymnax/Acrobot-v1": -100.0,
         "gymnax/MountainCarContinuous-v0": 90.0}
# the committed study moves the swarm in parameter units (swarm.scale=absolute, the default before layer units)
HYBRID = ["algo=ahpso_ppo", "swarm.scale=absolute"]
LEAN_KEYS = ["swarm.num_particles=5", "swarm.iterations=5", "swarm.interval=10", "swarm.patience=2"]
LEAN, LEAN_LAYER = HYBRID + LEAN_KEYS, ["algo=ahpso_ppo"] + LEAN_KEYS
# name: (overrides, what it is); `{threshold}` is the task's
VARIANTS = {
    "ppo": (["algo=ppo"], "PPO alone"),
    "ahpso": (HYBRID, "AHPSO-PPO's defaults but for the units: 20 particles x 20 iterations every 5 PPO iterations, "
                      "the swarm in parameter units"),
    "ahpso_layer": (["algo=ahpso_ppo"], "AHPSO-PPO's defaults: ahpso in layer units (swarm.scale=layer)"),
    "lean": (LEAN, "5 particles x 5 iterations every 10 PPO iterations, a phase stops after 2 evaluations "
                   "without a gbest improvement"),
    "lean_layer": (LEAN_LAYER, "lean as shipped: in layer units (swarm.scale=layer)"),
    "lean_reuse": (LEAN + ["swarm.reuse=ppo_batch"], "lean, its 4 fresh episodes of the adopted actor in "
                                                      "PPO's next batch"),
    "lean_while_below": (LEAN + ["swarm.skip_above={threshold}"], "lean, phases only in cycles whose mean "
                                                                  "training return is below the threshold"),
    "lean_reuse_layer": (LEAN_LAYER + ["swarm.reuse=ppo_batch"], "lean_reuse in layer units"),
    "lean_while_below_layer": (LEAN_LAYER + ["swarm.skip_above={threshold}"], "lean_while_below in layer units"),
    # the control for lean_reuse: the same fresh episodes reused, no search. All particles start on the
    # PPO actor (init_scale 0) and the phase stops after its start evaluation (any return >= -1e9), so
    # gbest is the PPO actor; the phase costs 5 greedy episodes beside the 4 reused ones.
    "reuse_no_search": (LEAN + ["swarm.reuse=ppo_batch", "swarm.init_scale=0", "swarm.stop_at_return=-1e9"],
                        "the control: lean_reuse's episodes reused, the search switched off"),
    # trap_study.py's explore_40, the configuration that escapes MountainCarContinuous-v0's trap
    "explore": (HYBRID + ["ppo.normalize_obs=true", "ppo.normalize_obs_preserve=true", "swarm.start=fresh",
                          "swarm.interval=1", "swarm.max_phases=1", "swarm.iterations=40",
                          "swarm.stop_at_return={threshold}", "swarm.actor_hold=50"],
                "one phase of 40 iterations from fresh actors after PPO's first iteration, stopped at the "
                "threshold, then 50 critic-only PPO iterations; observations normalised"),
}
EVAL_EVERY = 10  # PPO iterations (a multiple of every variant's swarm.interval)
MAX_OVERSPEND = 20  # a hybrid whose phases could spend more than this x B real steps gets fewer cycles
SPARE = 3  # ... enough cycles for SPARE x B real steps at the phases' upper bound, and one more
RETRIES = 2  # ... and trained again with more cycles where a seed ends short of B (`train_hybrid`)
FRACTIONS = (0.25, 0.5, 1.0)  # of B
QUICK = ["total_timesteps=8000", "max_episode_steps=50", "eval_episodes=2", "ppo.num_envs=4", "ppo.num_steps=50",
         "ppo.num_minibatches=2"]


def overrides_for(variant: str, task: str) -> list[str]:
    return [o.format(threshold=TASKS[task]) for o in VARIANTS[variant][0]]


def phase_upper_bound(cfg, max_steps: int) -> int:
    """The most real env steps one phase can take: every episode to the time limit."""
    s = cfg.swarm
    episodes = s.num_particles * (s.iterations + 1) * s.episodes + s.critic_episodes
    if s.accept == "verified":
        episodes += 2 * s.accept_episodes
    return episodes * max_steps


def ppo_budget(task: str, extra: list[str]) -> int:
    """B: PPO's real env steps a seed, its `total_timesteps` rounded down to whole iterations."""
    cfg = config.load([f"env={task}"] + extra)
    batch = cfg.ppo.num_envs * cfg.ppo.num_steps
    return cfg.total_timesteps // batch * batch


def hybrid_cycles(task: str, overrides: list[str], extra: list[str]) -> tuple[int, int, int]:
    """(cycles, PPO steps a cycle, the cycles of B PPO steps) for a hybrid run: B's cycles, or fewer
    where the phases could take the run past MAX_OVERSPEND x B real steps (see the module docstring)."""
    cfg = config.load([f"env={task}"] + extra + overrides)
    budget = ppo_budget(task, extra)
    per_cycle_ppo = cfg.ppo.num_envs * cfg.ppo.num_steps * cfg.swarm.interval
    full = cycles = budget // per_cycle_ppo
    bound = phase_upper_bound(cfg, training.make_env(cfg).max_episode_steps)
    per_cycle = per_cycle_ppo + bound
    phases = cycles if cfg.swarm.max_phases is None else min(cycles, cfg.swarm.max_phases)
    if cycles * per_cycle_ppo + phases * bound > MAX_OVERSPEND * budget:
        cycles = min(cycles, math.ceil(SPARE * budget / per_cycle) + 1)
    return cycles, per_cycle_ppo, full


def train_hybrid(task: str, overrides: list[str], seeds: int, extra: list[str], run_dir: Path):
    """A hybrid run given `hybrid_cycles`' cycles. Where a seed's real steps end short of B (its
    phases far cheaper than the upper bound: stopped early, at the task's maximum return), it is
    trained again with the cycles that the cheapest seed's measured real steps a cycle need to pass
    B, and one more, never more than B's PPO steps (up to RETRIES times). Returns (summary,
    curves, the `total_timesteps=` override)."""
    budget = ppo_budget(task, extra)
    cycles, per_cycle_ppo, full = hybrid_cycles(task, overrides, extra)
    for attempt in range(RETRIES + 1):
        override = [f"total_timesteps={cycles * per_cycle_ppo}"]
        summary, curves = train_or_reuse(task, overrides + override, seeds, extra, run_dir)
        shortest = min(summary["env_steps_per_seed"])
        if shortest >= budget or cycles >= full or attempt == RETRIES:
            return summary, curves, override
        cycles = min(full, math.ceil(budget * cycles / shortest) + 1)
        print(f"  a seed ended at {shortest:,} real steps, short of B: again with {cycles} cycles", flush=True)


def train_or_reuse(task: str, overrides: list[str], seeds: int, extra: list[str], run_dir: Path):
    """reproduce.train, or the finished run already in `run_dir` if its config is this one's
    (`--work`: an interrupted study goes on where it stopped)."""
    cfg = run_config(task, overrides, seeds, extra)
    done = run_dir / run_dir_lib.CONFIG_FILE
    if done.exists() and (run_dir / "summary.json").exists() and not (run_dir / "INCOMPLETE").exists():
        mine = run_dir.with_name(run_dir.name + ".config.yaml")
        run_dir_lib.write_config(mine, cfg)
        same = mine.read_text() == done.read_text()
        mine.unlink()
        if same:
            print("  (finished in --work: reused)", flush=True)
            return json.loads((run_dir / "summary.json").read_text()), read_curves(run_dir)
    return train(task, overrides, seeds, extra, run_dir)


def per_seed(curves: dict, budget: int, seconds: float) -> dict:
    filled, evals = forward_fill(curves["return"]), forward_fill(curves["eval"])
    out = {}
    for f in FRACTIONS:
        out[f"return_at_{f}B"] = stats.return_at_budget(filled, curves["env_steps"], f * budget)
    out["eval_at_B"] = stats.return_at_budget(evals, curves["env_steps"], budget, window=1)
    out["return_per_step_B"] = stats.mean_return_per_step(filled, curves["env_steps"], budget)
    wall = np.broadcast_to(curves["wall"][:, :1], filled.shape)  # one program: one clock for all seeds
    # a run that ended sooner stands at its end's return
    out["return_at_ppo_seconds"] = stats.return_at_budget(filled, wall, min(seconds, float(wall[-1, 0])))
    return out


def ci(x, seeds: int) -> str:
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    if len(x) == 0:
        return "n/a"
    return fmt(stats.iqm_ci(x), 1) + ("" if len(x) == seeds else f" ({len(x)} seeds)")


def paired(a, b, seeds: int) -> str:
    point, lo, hi, n = stats.paired_improvement(a, b)
    if n == 0:
        return "n/a"
    mark = " **+**" if lo > 0.5 else (" **-**" if hi < 0.5 else "")
    return f"{point:.2f} [{lo:.2f}, {hi:.2f}]{mark}" + ("" if n == seeds else f" ({n} seeds)")


def write(out: Path, results: dict, seeds: int, command: str, st: dict) -> str:
    """The table (returned and written, stamped with `st`) and the per-seed CSV."""
    date = datetime.date.today().isoformat()
    lines = [f"# Where does the swarm help? {seeds} seeds (0-{seeds - 1}, shared), each task's shipped defaults", "",
             f"`{command}`, jax {jax.__version__}, {jax.devices()[0].platform} ({len(jax.devices())} host devices), "
             f"{date}. B = PPO's own budget in real env steps (the swarm's included). IQM [95% CI] over the seeds; "
             "P = paired P(variant > PPO) on the same seeds [95% CI], **+** / **-** where the CI is above / below 0.5.",
             "", "Variants:", ""]
    for name, (overrides, what) in VARIANTS.items():
        if any(name in r for r in results.values()):
            lines.append(f"- `{name}`: {what} (`{' '.join(overrides)}`).")
    lines += ["", "| task (B) | variant | return at B/4 | P | return at B/2 | P | return at B | P | eval at B | P "
              "| return per step to B | return at PPO's seconds | P | s per 1M real steps | real steps per phase "
              "| PPO steps given |", "|" + "---|" * 16]
    for task, runs in results.items():
        base = runs["ppo"]["per_seed"]
        for name, r in runs.items():
            x = r["per_seed"]
            cells = []
            for key in [f"return_at_{f}B" for f in FRACTIONS] + ["eval_at_B"]:
                cells += [ci(x[key], seeds), "" if name == "ppo" else paired(x[key], base[key], seeds)]
            cells += [ci(x["return_per_step_B"], seeds), ci(x["return_at_ppo_seconds"], seeds),
                      "" if name == "ppo" else paired(x["return_at_ppo_seconds"], base["return_at_ppo_seconds"], seeds),
                      f"{r['s_per_million']:.1f}", f"{r['real_per_phase']:,.0f}" if r["phases"] else "-",
                      f"{r['ppo_steps']:,}"]
            lines.append(f"| {task} ({r['budget']:,}) | {name} | " + " | ".join(cells) + " |")
    text = "\n".join(lines) + "\n"
    (out / "table.md").write_text(stamp_lines(st) + text)
    keys = list(next(iter(next(iter(results.values())).values()))["per_seed"])
    write_csv(out / "per_seed.csv", ["task", "variant", "seed"] + keys,
              ([task, name, s] + [float(r["per_seed"][k][s]) for k in keys]
               for task, runs in results.items() for name, r in runs.items() for s in range(seeds)), st)
    return text


def plot(out: Path, results: dict, st: dict) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(results), figsize=(4.2 * len(results), 3.4), squeeze=False)
    for ax, (task, runs) in zip(axes[0], results.items()):
        budget = runs["ppo"]["budget"]
        grid = np.linspace(0, budget, 60)[1:]
        for name, r in runs.items():
            filled, steps = forward_fill(r["curves"]["return"]), r["curves"]["env_steps"]
            # each seed's return at each grid point: its last iteration within it (NaN before the first, past the end)
            at = np.full((len(grid), filled.shape[1]), np.nan)
            for s in range(filled.shape[1]):
                i = np.searchsorted(steps[:, s], grid, "right") - 1
                ok = (i >= 0) & (grid <= steps[-1, s])
                at[ok, s] = filled[i[ok], s]
            ax.plot(grid, [stats.iqm(row[np.isfinite(row)]) if np.isfinite(row).any() else np.nan for row in at],
                    label=name)
        ax.set_title(task, fontsize=9)
        ax.set_xlabel("real env steps (the swarm's included)")
        ax.axhline(TASKS[task], color="grey", lw=0.5, ls="--")
    axes[0][0].set_ylabel("training return, IQM over seeds")
    axes[0][-1].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "curves.png", dpi=110, metadata=png_metadata(st))


def main(argv=None):
    host_devices.split_cpu()  # one host device per core, before JAX starts
    st = stamp()  # the code as it is when the run starts
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tasks", default=",".join(TASKS), help="comma-separated, from: " + ", ".join(TASKS))
    ap.add_argument("--variants", default=",".join(VARIANTS), help="comma-separated, from: " + ", ".join(VARIANTS))
    ap.add_argument("--seeds", type=int, default=8)
    ap.add_argument("--quick", action="store_true", help="tiny budgets, 2 seeds: checks the script runs")
    ap.add_argument("--out", default="swarm_study", help="results/<out>/ (or a path)")
    ap.add_argument("--work", help="keep the run directories here, and reuse the finished ones of the same "
                                   "config (default: a temporary directory, removed)")
    args = ap.parse_args(argv)
    tasks, variants = args.tasks.split(","), args.variants.split(",")
    for flag, given, valid in (("--tasks", tasks, TASKS), ("--variants", variants, VARIANTS)):
        unknown = [x for x in given if x not in valid]
        if unknown:
            ap.error(f"{flag} {','.join(unknown)}: not in the study; valid: {', '.join(valid)}")
    if "ppo" not in variants:
        ap.error("--variants must include ppo (every other variant is paired against it)")
    variants = ["ppo"] + [v for v in variants if v != "ppo"]
    seeds = 2 if args.quick else args.seeds
    extra = QUICK if args.quick else []
    out = RESULTS / args.out if "/" not in args.out else Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    work = Path(args.work) if args.work else Path(tempfile.mkdtemp(prefix="swarm_study_"))
    work.mkdir(parents=True, exist_ok=True)
    results = {}
    try:
        for task in tasks:
            results[task] = {}
            for name in variants:
                overrides = overrides_for(name, task) + [f"eval_every={EVAL_EVERY}", "checkpoint_every=0"]
                budget = ppo_budget(task, extra)
                print(f"{task}: {name}, {seeds} seeds ...", flush=True)
                run_dir = work / f"{task.replace('/', '-')}-{name}"
                if name == "ppo":
                    summary, curves = train_or_reuse(task, overrides, seeds, extra, run_dir)
                else:
                    summary, curves, budget_override = train_hybrid(task, overrides, seeds, extra, run_dir)
                    print(f"  {' '.join(budget_override)}", flush=True)
                # PPO's run's end on its own clock (metrics.csv's wall_time_s, all seeds together)
                ppo_seconds = (results[task]["ppo"]["curves"] if name != "ppo" else curves)["wall"][-1, 0]
                phases = summary.get("swarm_phases", 0)
                results[task][name] = {
                    "per_seed": per_seed(curves, budget, ppo_seconds), "curves": curves, "budget": budget,
                    "seconds": summary["train_time_s"], "phases": phases,
                    "s_per_million": 1e6 * summary["train_time_s"] / summary["env_steps_total"],
                    "real_per_phase": summary["env_steps_swarm_total"] / seeds / max(phases, 1),
                    "ppo_steps": summary["env_steps_ppo_total"] // seeds}
                print(f"  {summary['train_time_s']:.0f} s, {summary['env_steps_total'] // seeds:,} real steps a seed, "
                      f"return at B {np.round(results[task][name]['per_seed']['return_at_1.0B'], 1)}", flush=True)
    finally:
        if not args.work:
            shutil.rmtree(work, ignore_errors=True)
    command = " ".join(["cd experiments && python swarm_study.py"] + (sys.argv[1:] if argv is None else argv))
    print(write(out, results, seeds, command, st))
    plot(out, results, st)


if __name__ == "__main__":
    main()
