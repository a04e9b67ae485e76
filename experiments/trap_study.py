"""Does the swarm escape a trap that holds PPO? MountainCarContinuous-v0, 16 paired seeds.

    cd experiments && python trap_study.py                 # every variant, 16 seeds, ~30 min on 2 cores
    python trap_study.py --variants ppo,explore --seeds 4
    python trap_study.py --quick --out DIR                 # tiny budgets, 2 seeds: a smoke run
    python trap_study.py --task deepsea12 --out trap_study_deepsea   # DeepSea of size 12, ~15 min
    python trap_study.py --task mc --out trap_study_mc               # MountainCar-v0, ~12 min

Every variant is gymnax-blines' PPO setting (`trap_ppo.py`'s `mcc_gymnax_blines`, PPO's best
published setting this trainer can run: 0 of 16 seeds solve it), 1M PPO env steps:

- `ppo`: that setting as published;
- `ppo_norm`: with the inputs the exploring hybrid uses (`ppo.normalize_obs=true` and
  `ppo.normalize_obs_preserve=true`): the same network and settings, no swarm;
- `ppo_wide`: `ppo_norm` with cheap exploration, a wider start (`network.init_log_std=1`, std 2.7);
- `explore`: `ppo_norm` with one swarm phase after PPO's first iteration whose particles 1.. are
  fresh actors (`swarm.start=fresh swarm.interval=1 swarm.max_phases=1`), stopped once gbest's
  return reaches the threshold (`swarm.stop_at_return=90`), and PPO's next 50 iterations moving the
  critic only (`swarm.actor_hold=50`: the critic learns the adopted actor's values first);
- `no_search`: `explore` with the phase stopped at its start evaluation (`swarm.stop_at_return=-1e9`):
  the best of the start draws (PPO's actor and 19 fresh ones) is adopted, with no swarm move;
- `explore_3`: `explore` with phases in the first 3 cycles (`swarm.max_phases=3`): a seed whose first
  phase found nothing searches again (a phase whose start already holds the flag stops at once);
- `explore_40`: `explore` with phases of 40 swarm iterations instead of 20.
- `explore_stuck`: `explore_40` with its phase where PPO is stuck instead of after PPO's first
  iteration: once the training return has not risen more than 1 above its best in 5 returns in a
  row (`swarm.stuck_after=5 swarm.stuck_margin=1`), any cycle, never at or above 90
  (`swarm.skip_above=90`); a phase that finds nothing is followed by another once PPO is stuck again.
- `explore_stuck_quiet`: `explore_stuck` whose detector stays quiet once the task has been solved:
  no phase from the cycle where a PPO iteration's training return first reached 90, whatever it
  does after (`swarm.skip_once_reached=90` in place of `swarm.skip_above=90`).
- `swarm_alone`: the control with no PPO after the search: `explore_40` whose hold outlasts the
  run (`swarm.actor_hold=10000`), so the actor the phase adopts acts, as adopted (its log-std
  too), for the rest of the run; PPO's iterations only play it (and train the critic). Is the
  search the whole answer? Only PPO's first iteration, before the phase, moves PPO's own actor
  (particle 0).
- `explore_layer`: `explore_40` with the swarm's units each layer's scale (`swarm.scale=layer`), so
  the velocity clamp of 0.05 is 5% of a layer's scale a step (absolute, it is ~50 of the output
  layer's and ~0.3 of a hidden layer's); `explore_layer_1`: the same with one layer scale a step
  (`swarm.v_max=1 swarm.sigma=1`).

`--task deepsea12`: gymnax DeepSea-bsuite of size 12 (`env_kwargs.size=12`), gymnax-blines' PPO setting
(`trap_ppo.py`'s `deepsea12_gymnax_blines`: it solves 1 of 16 seeds there, 13 of 16 at gymnax's
size 8), threshold 0.9 (the treasure on more than 90% of episodes), its own variants:

- `ppo`; `ppo_entropy`: cheap exploration, the entropy bonus 0.05 (the setting's: 0.01);
- `explore`: one phase after PPO's first iteration of 200 swarm iterations whose particles 1.. are
  fresh actors (`swarm.start=fresh swarm.start_gain=100`: the gain leaves a fresh actor's greedy
  actions as they are and sets its output layer's scale against the swarm's absolute steps; chosen
  in a 4-seed pilot), the fitness's behaviour term on (`swarm.progress_weight=1`: the return plus
  the furthest column reached, 0 to 1, so a move right that does not reach the treasure is seen
  as progress, not as its cost), stopped once gbest holds the treasure (fitness 0.9 + 1), the
  adopted actor's logits x 30 (`swarm.adopt_gain=30`: its greedy path, sampled), and PPO's next
  50 iterations moving the critic only;
- `no_search`: `explore` stopped at its start evaluation; `explore_return`: `explore` with the
  return alone as fitness (`swarm.progress_weight=0`); `explore_unsharpened`: `explore` with the
  adopted logits as found (`swarm.adopt_gain=1`); `explore_adopt10`, `explore_adopt100`: `explore`
  with the adopted logits x 10 and x 100; `explore_lr1e-4`, `explore_ent05`: `explore` with PPO's
  learning rate 1e-4 (the setting's: 5e-4) or its entropy bonus 0.05 (0.01), whether smaller
  steps or more entropy keep the treasure once found (not the published setting).

`--task mc`: gymnax MountainCar-v0 (discrete), RL Zoo's PPO setting (`trap_ppo.py`'s `mc_sb3_zoo`:
it solves 16 of 16 seeds, so the question is the real env steps until -110 holds), its own variants:

- `ppo`; `explore`: one phase after PPO's first iteration of 40 swarm iterations whose particles
  1.. are fresh actors, the behaviour term on (`swarm.progress_weight=10`: the return, -200 for a
  seed that never reaches the flag, plus 10 x the furthest position reached, 0 at -1.2 to 1 at the
  flag), stopped once gbest reaches the flag within -110, the adopted logits x 10
  (`swarm.adopt_gain=10`), and PPO's next 50 iterations moving the critic only;
- `no_search`: `explore` stopped at its start evaluation; `explore_unsharpened`: `explore` with the
  adopted logits as found (`swarm.adopt_gain=1`);
- `ppo_preserve`, `explore_preserve`, `no_search_preserve`: `ppo`, `explore` and `no_search` with
  the observation statistics' updates preserving what the networks compute
  (`ppo.normalize_obs_preserve=true`, as the MountainCarContinuous-v0 variants: a found actor
  keeps its behaviour while the statistics move), no longer RL Zoo's setting.

Per seed: solved (the training return holds the task's threshold for 5 PPO iterations in a row, within 1M real env
steps, the phase's counted), the real env steps until it holds, the final deterministic return
(10 episodes), the phase's real env steps, the first phase's gbest return and its move (the
adopted actor's root-mean-square distance from PPO's, in layer scales: `swarm_move`). The table pairs each variant against `ppo` and
`explore` against `no_search` on the same seeds (`stats.paired_improvement` on solved, and on the
real env steps to solve, an unsolved seed never; ties count half). Writes experiments/results/<out>/: `table.md`, `per_seed.csv`, `curves.csv.gz`, stamped.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np

from ahpso_jax import host_devices, stats
from ahpso_jax.run.run_dir import forward_fill
from common import RESULTS, stamp, stamp_lines, write_csv, write_md
from reproduce import fmt, read_columns, train
from trap_ppo import HOLD, QUICK, SETTINGS, THRESHOLD, rows_of_curves

TASK = SETTINGS["mcc_gymnax_blines"][0]
BUDGET = 1_000_000  # real env steps (PPO's and the phase's) within which a seed must solve
NORM = ["ppo.normalize_obs=true", "ppo.normalize_obs_preserve=true"]
# a phase from fresh actors, in parameter units (swarm.scale=absolute): a fresh output layer's scale is ~0.01,
# so its layer units barely move it (explore_layer)
FRESH = ["algo=ahpso_ppo", "swarm.scale=absolute", "swarm.start=fresh"]
EXPLORE = NORM + FRESH + ["swarm.interval=1", "swarm.max_phases=1", "swarm.stop_at_return=90", "swarm.actor_hold=50"]
SWARM_ALONE_HOLD = 10_000  # more PPO iterations than the run has: PPO never moves the adopted actor
VARIANTS = {
    "ppo": ["algo=ppo"],
    "ppo_norm": ["algo=ppo"] + NORM,
    "ppo_wide": ["algo=ppo"] + NORM + ["network.init_log_std=1.0"],
    "explore": EXPLORE,
    "no_search": EXPLORE + ["swarm.stop_at_return=-1e9"],
    "explore_3": EXPLORE + ["swarm.max_phases=3"],
    "explore_40": EXPLORE + ["swarm.iterations=40"],
    "explore_stuck": EXPLORE + ["swarm.iterations=40", "swarm.max_phases=null", "swarm.stuck_after=5",
                                "swarm.stuck_margin=1", "swarm.skip_above=90"],
    "explore_stuck_quiet": EXPLORE + ["swarm.iterations=40", "swarm.max_phases=null", "swarm.stuck_after=5",
                                      "swarm.stuck_margin=1", "swarm.skip_once_reached=90"],
    "swarm_alone": EXPLORE + ["swarm.iterations=40", f"swarm.actor_hold={SWARM_ALONE_HOLD}"],
    "explore_layer": EXPLORE + ["swarm.iterations=40", "swarm.scale=layer"],
    "explore_layer_1": EXPLORE + ["swarm.iterations=40", "swarm.scale=layer", "swarm.v_max=1", "swarm.sigma=1"],
}
DEEPSEA_EXPLORE = FRESH + ["swarm.start_gain=100", "swarm.interval=1",
                   "swarm.max_phases=1", "swarm.iterations=200", "swarm.stop_at_return=0.9", "swarm.progress_weight=1",
                   "swarm.adopt_gain=30", "swarm.actor_hold=50"]
DEEPSEA_VARIANTS = {
    "ppo": ["algo=ppo"],
    "ppo_entropy": ["algo=ppo", "ppo.ent_coef=0.05"],
    "explore": DEEPSEA_EXPLORE,
    "no_search": DEEPSEA_EXPLORE + ["swarm.stop_at_return=-1e9"],
    "explore_return": DEEPSEA_EXPLORE + ["swarm.progress_weight=0"],
    "explore_unsharpened": DEEPSEA_EXPLORE + ["swarm.adopt_gain=1"],
    "explore_adopt10": DEEPSEA_EXPLORE + ["swarm.adopt_gain=10"],
    "explore_adopt100": DEEPSEA_EXPLORE + ["swarm.adopt_gain=100"],
    "explore_lr1e-4": DEEPSEA_EXPLORE + ["ppo.lr=1e-4"],
    "explore_ent05": DEEPSEA_EXPLORE + ["ppo.ent_coef=0.05"],
}
MC_EXPLORE = FRESH + ["swarm.interval=1", "swarm.max_phases=1", "swarm.iterations=40",
              "swarm.stop_at_return=-110", "swarm.progress_weight=10", "swarm.adopt_gain=10", "swarm.actor_hold=50"]
PRESERVE = "ppo.normalize_obs_preserve=true"
MC_VARIANTS = {
    "ppo": ["algo=ppo"],
    "explore": MC_EXPLORE,
    "no_search": MC_EXPLORE + ["swarm.stop_at_return=-1e9"],
    "explore_unsharpened": MC_EXPLORE + ["swarm.adopt_gain=1"],
    "ppo_preserve": ["algo=ppo", PRESERVE],
    "explore_preserve": MC_EXPLORE + [PRESERVE],
    "no_search_preserve": MC_EXPLORE + [PRESERVE, "swarm.stop_at_return=-1e9"],
}
# --task: (its PPO setting in trap_ppo.SETTINGS: the env, its overrides, their source; the variants)
TASKS = {"mcc": ("mcc_gymnax_blines", VARIANTS), "deepsea12": ("deepsea12_gymnax_blines", DEEPSEA_VARIANTS),
         "mc": ("mc_sb3_zoo", MC_VARIANTS)}
EVAL_EVERY = 50  # PPO iterations


def progress_weight(overrides: list[str]) -> float:
    """The variant's swarm.progress_weight (its last override of it; 0 if none)."""
    values = [float(o.split("=", 1)[1]) for o in overrides if o.startswith("swarm.progress_weight=")]
    return values[-1] if values else 0.0


def numbers(task: str, summary: dict, curves: dict, run_dir: Path, hybrid: bool) -> dict:
    """Per seed: solved within BUDGET real steps (0/1), the real env steps when the threshold first
    held (NaN if never within it), the final evaluation return, the best training return, the
    phase's real env steps, the first phase's gbest return on its fitness episode and the adopted
    actor's move in layer scales (NaN without a phase)."""
    filled = forward_fill(curves["return"])
    first = stats.first_sustained(filled, THRESHOLD[task], HOLD)
    seeds = filled.shape[1]
    at = np.array([curves["env_steps"][f + HOLD - 1, s] if f >= 0 else np.nan for s, f in enumerate(first)])
    solved = np.isfinite(at) & (at <= BUDGET)
    phase_steps, gbest, move = np.zeros(seeds), np.full(seeds, np.nan), np.full(seeds, np.nan)
    if hybrid:
        steps, best, moved = read_columns(run_dir, "env_steps_swarm", "swarm_best_return", "swarm_move")  # steps: cumulative
        ran = np.isfinite(best)  # the cycles whose phase ran: gbest's return and move of the first one
        phase_steps = steps[-1]
        first_phase = ran.argmax(axis=0), np.arange(seeds)
        gbest = np.where(ran.any(axis=0), best[first_phase], np.nan)
        move = np.where(ran.any(axis=0), moved[first_phase], np.nan)
    return {"solved": solved.astype(float), "env_steps_to_solve": np.where(solved, at, np.nan),
            "final_eval_return": np.array(summary["final_return"], float),
            "best_training_return": np.nanmax(curves["return"], axis=0),
            "phase_env_steps": phase_steps, "phase_gbest_return": gbest, "phase_gbest_move": move}


def paired(a, b) -> str:
    point, lo, hi, _ = stats.paired_improvement(a, b)
    return f"{point:.2f} [{lo:.2f}, {hi:.2f}]" + (" **+**" if lo > 0.5 else (" **-**" if hi < 0.5 else ""))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--task", default="mcc", choices=list(TASKS), help="mcc: MountainCarContinuous-v0; "
                        "deepsea12: DeepSea-bsuite of size 12; mc: MountainCar-v0 (each its own variants)")
    parser.add_argument("--variants", default=None, help="comma-separated (default: every one of the task's); "
                        + "; ".join(f"{t}: {', '.join(v)}" for t, (_, v) in TASKS.items()))
    parser.add_argument("--seeds", type=int, default=16)
    parser.add_argument("--first-seed", type=int, default=0, help="seeds FIRST .. FIRST + seeds - 1 (a confirmation "
                        "on seeds no variant was chosen on)")
    parser.add_argument("--quick", action="store_true", help="tiny budgets, 2 seeds (a smoke run)")
    parser.add_argument("--out", default="trap_study", help="folder under experiments/results/ (or a path)")
    args = parser.parse_args()
    setting, variants = TASKS[args.task]
    task, base, source = SETTINGS[setting][:3]
    names = args.variants.split(",") if args.variants else list(variants)
    unknown = [n for n in names if n not in variants]
    if unknown:
        parser.error(f"--variants: unknown {', '.join(unknown)}; valid for --task {args.task}: {', '.join(variants)}")
    seeds = 2 if args.quick else args.seeds
    host_devices.split_cpu(seeds)
    out = RESULTS / args.out
    s = stamp()
    per_seed, rows, curve_rows = {}, [], []
    with tempfile.TemporaryDirectory() as work:
        for name in names:
            print(name, flush=True)
            run_dir = Path(work) / name
            summary, curves = train(task, base + variants[name] + (QUICK if args.quick else []), seeds,
                                    [f"eval_every={EVAL_EVERY}", f"seed={args.first_seed}"], run_dir)
            per_seed[name] = numbers(task, summary, curves, run_dir, "algo=ahpso_ppo" in variants[name])
            rows += [[name, args.first_seed + seed] + [f"{per_seed[name][k][seed]:.10g}" for k in per_seed[name]]
                     for seed in range(seeds)]
            curve_rows += rows_of_curves(name, curves, args.first_seed)
    write_csv(out / "per_seed.csv", ["variant", "seed"] + list(next(iter(per_seed.values()))), rows, s)
    write_csv(out / "curves.csv.gz", ["variant", "seed", "iteration", "env_steps", "return_mean", "eval_return"],
              sorted(curve_rows, key=lambda r: (names.index(r[0]), r[1], r[2])), s)

    first, last = args.first_seed, args.first_seed + seeds - 1
    size = next((o.split("=")[1] for o in base if o.startswith("env_kwargs.size=")), None)
    steps_score = {n: -np.nan_to_num(num["env_steps_to_solve"], nan=2 * BUDGET) for n, num in per_seed.items()}
    lines = [f"# Escaping the trap: {task}{f' of size {size}' if size else ''}, {seeds} paired seeds ({first}-{last}); "
             "IQM [95% CI]", "",
             f"PPO at {source}, 1M PPO env steps. Solved: the training return holds "
             f"{THRESHOLD[task]:g} for {HOLD} PPO iterations in a row within {BUDGET:,} real env steps (the "
             "phase's counted). P: paired over the seeds, the share where the row solves and the other does "
             "not (ties half), or where it solves in fewer real env steps (an unsolved seed: never), 95% bootstrap CI; **+** / **-**: the CI above / below 0.5. The phase found it: gbest's "
             f"fitness at or above {THRESHOLD[task]:g} (plus swarm.progress_weight, with the behaviour term: "
             "the fitness is the return plus that weight times the progress).", "",
             "| variant | overrides | solved | P(solved, vs ppo) | P(fewer steps to solve, vs ppo) | real env steps to solve | final evaluation "
             "return | the phase's real env steps | the phase found it | the first adopted actor's "
             "move (layer scales) |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for name, num in per_seed.items():
        against_ppo = "ppo" in per_seed and name != "ppo"
        vs = paired(num["solved"], per_seed["ppo"]["solved"]) if against_ppo else ""
        vs_steps = paired(steps_score[name], steps_score["ppo"]) if against_ppo else ""
        to_solve = num["env_steps_to_solve"][np.isfinite(num["env_steps_to_solve"])]
        hybrid = "algo=ahpso_ppo" in variants[name]
        found = THRESHOLD[task] + progress_weight(variants[name])
        lines.append(f"| {name} | `{' '.join(variants[name])}` | {int(num['solved'].sum())}/{seeds} | {vs} | {vs_steps} | "
                     + (f"{fmt(stats.iqm_ci(to_solve), 0)} ({len(to_solve)} seeds)" if len(to_solve) else "n/a")
                     + f" | {fmt(stats.iqm_ci(num['final_eval_return']), 1)} | "
                     + (f"{fmt(stats.iqm_ci(num['phase_env_steps']), 0)} | "
                        f"{int((num['phase_gbest_return'] >= found).sum())}/{seeds} | "
                        f"{fmt(stats.iqm_ci(num['phase_gbest_move']), 2)} |" if hybrid else "| | |"))
    explorers = [n for n in per_seed if n.startswith("explore")]
    if explorers and "no_search" in per_seed:
        lines += ["", "Search against the no-search control (the best start draw adopted, no swarm move), P(the "
                  "row solves, no_search does not):", ""]
        lines += [f"- {n}: {paired(per_seed[n]['solved'], per_seed['no_search']['solved'])}; fewer real env steps to "
                  f"solve: {paired(steps_score[n], steps_score['no_search'])}" for n in explorers]
    if "explore_40" in per_seed and "swarm_alone" in per_seed:
        lines += ["", "PPO after the search against the search alone, P(explore_40 solves, swarm_alone does not): "
                  + paired(per_seed["explore_40"]["solved"], per_seed["swarm_alone"]["solved"])]
    write_md(out / "table.md", "\n".join(lines) + "\n", s)
    print("\n".join(lines))
    print(stamp_lines(s))


if __name__ == "__main__":
    main()
