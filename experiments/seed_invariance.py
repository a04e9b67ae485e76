"""Is a seed a seed? Each seed of a multi-seed run against the same seed run alone, bit for bit,
on 1, 2 and 4 host devices, with `deterministic_batching` on and off; and what it costs.

    cd experiments && python seed_invariance.py            # ~15 min on 2 cores
    python seed_invariance.py --quick                      # ppo only, seeds 1/3/8, 1 and 2 devices

For every algorithm, mode, device count and seed count (1, 3, 4, 8, 16), a worker process (the
device count is fixed when JAX starts) trains tiny cartpole budgets and hashes, per seed, every
metric column, the final params and the final evaluation; a seed is "identical" when its hash
equals the hash of the same seed trained with `num_seeds=1` on one device. Then, on the 2
devices of this machine, the train time of each algorithm's default budget, 8 seeds and 1, with
the mode on and off (one process, side by side).

Writes experiments/results/seed_invariance.md and .json.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import subprocess
import sys
import time
from pathlib import Path

from common import RESULTS, stamp, write_json, write_md  # noqa: E402
TINY = {"ppo": ["total_timesteps=8192"],
        "ahpso_ppo": ["total_timesteps=8192", "swarm.num_particles=6", "swarm.iterations=3"],
        "ddpg": ["total_timesteps=4096", "ddpg.warmup_steps=1024"]}
TIMING = {"ppo": [], "ahpso_ppo": [], "ddpg": ["total_timesteps=50000"]}  # cartpole defaults; DDPG shorter
SEED_COUNTS = (1, 3, 4, 8, 16)
DEVICES = (1, 2, 4)
MODES = ("true", "false")


def worker(algos, seed_counts, out: Path) -> None:
    import jax
    import numpy as np

    from ahpso_jax import config, training

    def digests(algo, mode, num_seeds, seeds=None):
        """Per seed, a hash of its metrics, params and final returns. `seeds`: run each of them
        alone (num_seeds=1) through one compiled program."""
        cfg = config.load([f"algo={algo}", "env=cartpole", f"num_seeds={num_seeds}", "progress=false",
                           f"deterministic_batching={mode}", "eval_episodes=2"] + TINY[algo])
        trainer = training.make_train(cfg)
        train = jax.jit(trainer.train)
        keys = training.seed_keys(cfg)
        batches = [keys] if seeds is None else [jax.vmap(jax.random.PRNGKey)(np.arange(s, s + 1)) for s in seeds]
        out = []
        for batch in batches:
            state, metrics, final = jax.tree.map(np.asarray, train(batch))
            params = jax.tree.leaves(trainer.params_of(state))
            for s in range(final.shape[0]):
                h = hashlib.sha1()
                for name in sorted(metrics):
                    h.update(np.ascontiguousarray(metrics[name][:, s]).tobytes())
                for leaf in params:
                    h.update(np.ascontiguousarray(leaf[s]).tobytes())
                h.update(np.ascontiguousarray(final[s]).tobytes())
                out.append(h.hexdigest())
        return out

    result = {}
    for algo in algos:
        for mode in MODES:
            key = f"{algo}/{mode}"
            result[key] = {str(n): digests(algo, mode, n) for n in seed_counts if n > 1}
            result[key]["solo"] = digests(algo, mode, 1, seeds=range(max(seed_counts)))
            print(f"  {key} done", flush=True)
    out.write_text(json.dumps({"devices": len(jax.devices()), "digests": result}))


def timing(algos) -> dict:
    """Train seconds of each algorithm's cartpole budget (`TIMING`), mode on and off, 1 and 8 seeds."""
    import jax

    from ahpso_jax import config, training

    rows = {}
    for algo in algos:
        for seeds in (1, 8):
            for mode in MODES * 2:  # twice, interleaved: this machine is noisy
                cfg = config.load([f"algo={algo}", "env=cartpole", f"num_seeds={seeds}", "progress=false",
                                   f"deterministic_batching={mode}"] + TIMING[algo])
                trainer = training.make_train(cfg)
                keys = training.seed_keys(cfg)
                compiled = jax.jit(trainer.train).lower(keys).compile(training.compiler_options())
                jax.block_until_ready(compiled(keys))
                t = time.perf_counter()
                jax.block_until_ready(compiled(keys))
                rows.setdefault(f"{algo}/{seeds}/{mode}", []).append(time.perf_counter() - t)
                print(f"  timing {algo} {seeds} seeds deterministic_batching={mode}: "
                      f"{rows[f'{algo}/{seeds}/{mode}'][-1]:.2f} s", flush=True)
    return {k: min(v) for k, v in rows.items()}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--worker", type=Path, help=argparse.SUPPRESS)
    ap.add_argument("--algos", default="ppo,ahpso_ppo,ddpg")
    ap.add_argument("--seed-counts", default=",".join(map(str, SEED_COUNTS)))
    args = ap.parse_args()
    st = stamp()  # the code as it is when the run starts
    algos = args.algos.split(",")
    seed_counts = [int(n) for n in args.seed_counts.split(",")]
    if args.worker:
        return worker(algos, seed_counts, args.worker)
    devices = DEVICES
    if args.quick:
        algos, seed_counts, devices = ["ppo"], [1, 3, 8], (1, 2)
    runs = {}
    for n in devices:
        out = RESULTS / f".seed_invariance_{n}.json"
        env = {**os.environ, "XLA_FLAGS": f"--xla_force_host_platform_device_count={n}"}
        print(f"{n} device(s):", flush=True)
        subprocess.run([sys.executable, __file__, "--worker", str(out), "--algos", ",".join(algos),
                        "--seed-counts", ",".join(map(str, seed_counts))], env=env, check=True)
        runs[n] = json.loads(out.read_text())
        out.unlink()
    reference = {key: d["solo"] for key, d in runs[devices[0]]["digests"].items()}
    table = {}
    for n, run in runs.items():
        for key, d in run["digests"].items():
            for count in [c for c in seed_counts if c > 1]:
                same = sum(a == b for a, b in zip(d[str(count)], reference[key]))
                table[f"{key}/{n}/{count}"] = (same, count)
            table[f"{key}/{n}/solo"] = (sum(a == b for a, b in zip(d["solo"], reference[key])), len(d["solo"]))

    from ahpso_jax import host_devices

    host_devices.split_cpu()
    times = {} if args.quick else timing(algos)
    counts = [c for c in seed_counts if c > 1]
    lines = ["# Each seed against the same seed alone (num_seeds=1, one device), bit for bit",
             "", "Seeds whose metrics, final params and final evaluation are identical to their solo run, "
             "tiny cartpole budgets (`python experiments/seed_invariance.py`):", "",
             "| algo | deterministic_batching | devices | " + " | ".join(f"{c} seeds" for c in counts)
             + " | solo on this device count |", "|---|---|---|" + "---|" * len(counts) + "---|"]
    for algo in algos:
        for mode in MODES:
            for n in devices:
                cells = [f"{table[f'{algo}/{mode}/{n}/{c}'][0]}/{c}" for c in counts]
                solo = table[f"{algo}/{mode}/{n}/solo"]
                lines.append(f"| {algo} | {mode} | {n} | " + " | ".join(cells) + f" | {solo[0]}/{solo[1]} |")
    if times:
        lines += ["", "Train seconds, cartpole defaults (DDPG: 50,000 steps), 2 host devices (best of 2, "
                  "interleaved):", "",
                  "| algo | seeds | deterministic_batching=true | false | cost |", "|---|---|---|---|---|"]
        for algo in algos:
            for seeds in (1, 8):
                on, off = times[f"{algo}/{seeds}/true"], times[f"{algo}/{seeds}/false"]
                lines.append(f"| {algo} | {seeds} | {on:.2f} | {off:.2f} | {on / off - 1:+.0%} |")
    md = "\n".join(lines) + "\n"
    if args.quick:
        print(md)
    else:
        write_md(RESULTS / "seed_invariance.md", md, st)
        write_json(RESULTS / "seed_invariance.json",
                   {"identical": {k: list(v) for k, v in table.items()}, "train_s": times}, st)


if __name__ == "__main__":
    main()
