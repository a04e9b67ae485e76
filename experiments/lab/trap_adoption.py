"""What a phase finds on a trap from fresh starts, and whether PPO keeps it (MountainCarContinuous-v0).

    cd experiments && python lab/trap_adoption.py            # 8 variants x 4 seeds, ~8 min on 2 cores
    python lab/trap_adoption.py --seeds 2 --variants fresh    # one variant
    python lab/trap_adoption.py --variants fresh_preserve,fresh_preserve_hold10 --out trap_adoption_hold

PPO at gymnax-blines' setting (`trap_ppo.py`'s `mcc_gymnax_blines`) with `ppo.normalize_obs=true`
(without it no fresh actor reaches the flag: the raw velocity is ~0.07). One swarm phase after PPO's
first iteration (`swarm.interval=1 swarm.max_phases=1`), its particles 1.. fresh actors from the
network's initialiser (`swarm.start=fresh`), then PPO alone for the rest of the 1M steps. Variants
(`VARIANTS`): the phase alone; that with PPO's learning rate at 1e-9 (PPO's steps switched off:
only the observation statistics move); with `ppo.normalize_obs_preserve` (the statistics' updates keep the
adopted policy's function); that with PPO's learning rate at 1e-9 (PPO's steps switched off: does
the found policy keep acting as found while only the statistics move?); that with a small initial
log-std (the sampling policy close to the found mean); with `swarm.actor_hold` (the critic learns
the adopted actor's values for N PPO iterations before PPO's steps move the actor); and PPO with the same settings, no swarm.

Per seed: the phase's gbest return (its fitness episode) and whether gbest is a fresh actor (gain >
0), the deterministic evaluation return (10 episodes) at PPO iterations 10, 20 and 50 and at the
end, the best training return, and whether the training return held 90 for 5 iterations (solved).
Writes `experiments/results/trap_adoption.md` and `trap_adoption.csv`, stamped.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # experiments/: common.py, reproduce.py, trap_ppo.py
from common import RESULTS, stamp, write_csv, write_md  # noqa: E402

import numpy as np  # noqa: E402

from ahpso_jax import host_devices, stats  # noqa: E402
from ahpso_jax.run.run_dir import forward_fill  # noqa: E402
from reproduce import read_columns, train  # noqa: E402
from trap_ppo import SETTINGS, THRESHOLD  # noqa: E402

TASK, BLINES = SETTINGS["mcc_gymnax_blines"][:2]
BASE = BLINES + ["ppo.normalize_obs=true"]
EXPLORE = ["algo=ahpso_ppo", "swarm.scale=absolute", "swarm.start=fresh", "swarm.interval=1", "swarm.max_phases=1"]
PRESERVE = ["ppo.normalize_obs_preserve=true"]
VARIANTS = {
    "fresh": EXPLORE,
    "fresh_no_ppo_steps": EXPLORE + ["ppo.lr=1e-9", "total_timesteps=200000"],
    "fresh_preserve": EXPLORE + PRESERVE,
    "fresh_preserve_no_ppo_steps": EXPLORE + PRESERVE + ["ppo.lr=1e-9", "total_timesteps=200000"],
    "fresh_preserve_std0.14": EXPLORE + PRESERVE + ["network.init_log_std=-2"],
    # the critic first: after the phase adopts a fresh actor, PPO's next N iterations move the critic only
    "fresh_preserve_hold10": EXPLORE + PRESERVE + ["swarm.actor_hold=10"],
    "fresh_preserve_hold50": EXPLORE + PRESERVE + ["swarm.actor_hold=50"],
    "ppo_preserve": ["algo=ppo"] + PRESERVE,
}
EVAL_EVERY = 10
AT = (10, 20, 50)  # PPO iterations whose evaluation the table shows
HOLD = 5


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--variants", default=",".join(VARIANTS), help=f"comma-separated, of {', '.join(VARIANTS)}")
    parser.add_argument("--seeds", type=int, default=4)
    parser.add_argument("--out", default="trap_adoption", help="results name: experiments/results/OUT.md, .csv")
    args = parser.parse_args()
    names = args.variants.split(",")
    unknown = [n for n in names if n not in VARIANTS]
    if unknown:
        parser.error(f"--variants: unknown {', '.join(unknown)}; valid: {', '.join(VARIANTS)}")
    host_devices.split_cpu(args.seeds)
    s = stamp()
    rows, lines = [], [
        f"# Fresh-start phases on {TASK} and what PPO keeps, {args.seeds} seeds (0-{args.seeds - 1})", "",
        "gymnax-blines' PPO setting with `ppo.normalize_obs=true`; one phase after PPO's first iteration "
        "(`swarm.start=fresh swarm.interval=1 swarm.max_phases=1`). Per seed: the phase's gbest return on its "
        "fitness episode (* = a fresh actor, not the PPO actor), the deterministic evaluation return at PPO "
        f"iterations {', '.join(map(str, AT))} and at the end, the best training return; solved: the training "
        f"return holds {THRESHOLD[TASK]:g} for {HOLD} iterations.", "",
        "| variant | overrides | seed | phase's gbest return | evaluation at " + " | at ".join(map(str, AT))
        + " | final | best training return | solved |", "|---|---|---|---|---|---|---|---|---|---|"]
    with tempfile.TemporaryDirectory() as work:
        for name in names:
            print(name, flush=True)
            run_dir = Path(work) / name
            summary, curves = train(TASK, BASE + VARIANTS[name], args.seeds, [f"eval_every={EVAL_EVERY}"], run_dir)
            if name == "ppo_preserve":  # no phase
                best = gain = np.full(args.seeds, np.nan)
            else:  # the phase's metrics: the first cycle's (and only) iteration
                best, gain = (c[0] for c in read_columns(run_dir, "swarm_best_return", "swarm_gain"))
            solved = stats.first_sustained(forward_fill(curves["return"]), THRESHOLD[TASK], HOLD) >= 0
            for seed in range(args.seeds):
                evals = [curves["eval"][i - 1, seed] for i in AT] + [summary["final_return"][seed]]
                phase = "" if np.isnan(best[seed]) else f"{best[seed]:.1f}" + ("*" if gain[seed] > 0 else "")
                best_train = np.nanmax(curves["return"][:, seed])
                rows.append([name, seed, phase] + [f"{e:.1f}" for e in evals] + [f"{best_train:.1f}", int(solved[seed])])
                lines.append(f"| {name} | `{' '.join(VARIANTS[name])}` | {seed} | {phase} | "
                             + " | ".join(f"{e:.1f}" for e in evals) + f" | {best_train:.1f} | {'yes' if solved[seed] else 'no'} |")
    write_csv(RESULTS / f"{args.out}.csv", ["variant", "seed", "phase_gbest_return"]
              + [f"eval_at_{i}" for i in AT] + ["final_eval_return", "best_training_return", "solved"], rows, s)
    write_md(RESULTS / f"{args.out}.md", "\n".join(lines) + "\n", s)


if __name__ == "__main__":
    main()
