"""PPO against its peers on the same work: ours, PureJaxRL's own `ppo.py` and Rejax's PPO, interleaved.

    python experiments/bench_peers.py --purejaxrl SNAPSHOT/purejaxrl --anchor-python VENV/bin/python
    python experiments/bench_peers.py ... --rounds 3    # rounds of the three, interleaved (default 3)
    python experiments/bench_peers.py ... --split       # where each one's time goes: updates against the rest

The work is PureJaxRL's CartPole PPO (`ppo.py`'s `__main__`: 4 envs x 128 steps, 4 epochs of 4
minibatches, 5e5 env steps, 2 x 64 tanh actor and critic, one seed). Ours runs it as
`preset=purejaxrl_cartpole` (its network and loss; our GAE bootstraps on truncation), in a child
process set up as the CLI sets up one seed (one device, a one-thread XLA pool: `host_devices.py`).
PureJaxRL runs from a snapshot of its repository, unchanged (`purejaxrl_anchor.py`); Rejax from its
package, unchanged (`rejax_anchor.py`, which names its differences: a constant learning rate).
Both anchors run under `--anchor-python`, a venv with the same jax as ours and the anchors'
dependencies (distrax, gymnax, brax, navix for PureJaxRL's wrappers; rejax), twice: as a user runs
them (XLA's default CPU pool) and with `PJRT_NPROC=1`, the pool ours runs one seed on. Each timed
figure is the fastest of 3 runs of the compiled program; the rounds run the programs in turn (ours,
PureJaxRL, Rejax, ...), so a slow spell of the machine falls on all of them. The table gives, per
program, the median over the rounds of those fastest runs, and the ratio of the faster peer's to
ours. Writes experiments/results/bench_peers.{md,json}, stamped.

`--split` runs the three on the one-thread pool (ours' and the anchors' with `PJRT_NPROC=1`) at 2, 4
and 8 update epochs, everything else the same, and fits each program's time per iteration against the
epochs (as `lab/ppo_time_split.py` does for ours alone): the slope is one epoch of 4 minibatch steps
(the shuffle, the loss, its gradients, Adam), the intercept the rest of an iteration (the rollout of
4 x 128 steps, the values, GAE, the metrics). The gap to each peer is then split between the two.
Writes experiments/results/bench_peers_split.{md,json}, stamped.

`--ops` profiles short runs of each of the three at 4 and at 2 update epochs (one-thread pool,
OPS_RUNS, the same work) with XLA:CPU's per-thunk trace events on
(`--xla_cpu_enable_xprof_traceme`, which costs a few us a launch) and counts each operation's
launches and own time (its children's taken out) by its name in the compiled program, less the
trailing `.N`: the work operation by operation, per iteration (differences of two run lengths); the
two epoch counts split the launches between one epoch and the rest of an iteration. Writes
experiments/results/bench_peers_ops.{md,json}, stamped.
"""

from __future__ import annotations

import argparse
import gzip
import json
import os
import re
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from bench_ppo import PUREJAXRL_CARTPOLE, REPEATS, purejaxrl_anchor, run_anchor, time_training
from common import RESULTS, stamp, write_json, write_md


def rejax_anchor(python: str, threads: int | None = None) -> dict:
    """Rejax's PPO on PureJaxRL's work, timed by `rejax_anchor.py` in a subprocess under `python`."""
    return run_anchor(python, "rejax_anchor.py", [], threads)


SPLIT_EPOCHS = (2, 4, 8)
ITERATIONS = 976  # PureJaxRL's NUM_UPDATES: 5e5 // (4 envs x 128 steps); Rejax's and ours the same


def split(args, anchors: str, st: dict) -> None:
    """`--split`: each program's ms per iteration at SPLIT_EPOCHS epochs, fitted as epochs x one epoch + the rest."""
    programs = {
        "ours": lambda e: time_training(["env=cartpole"] + PUREJAXRL_CARTPOLE + [f"ppo.update_epochs={e}"],
                                        repeats=REPEATS),
        "PureJaxRL": lambda e: run_anchor(args.anchor_python, "purejaxrl_anchor.py",
                                          [args.purejaxrl, "--update-epochs", str(e)], threads=1),
        "Rejax": lambda e: run_anchor(args.anchor_python, "rejax_anchor.py", ["--epochs", str(e)], threads=1),
    }
    rounds = []
    for r in range(args.rounds):
        rounds.append({n: {} for n in programs})
        for e in SPLIT_EPOCHS:
            for name, run in programs.items():
                res = run(e)
                if name == "ours":
                    assert res["env_steps_per_seed"] == ITERATIONS * 512, res["env_steps_per_seed"]
                rounds[-1][name][e] = 1e3 * res["train_s"] / ITERATIONS
                print(f"round {r + 1}: {name}, {e} epochs: {rounds[-1][name][e]:.3f} ms an iteration", flush=True)
    fits = {}
    for name in programs:
        ms = {e: statistics.median(rd[name][e] for rd in rounds) for e in SPLIT_EPOCHS}
        slope, intercept = np.polyfit(SPLIT_EPOCHS, [ms[e] for e in SPLIT_EPOCHS], 1)
        fits[name] = {"ms_per_iteration": ms, "ms_per_epoch": float(slope), "ms_rest_of_iteration": float(intercept),
                      "minibatch_step_us": 1e3 * float(slope) / 4}
    ours = fits["ours"]
    lines = [f"# Where each program's time goes: PureJaxRL's CartPole work, 1 seed, one-thread pool, "
             f"{args.rounds} interleaved rounds", "",
             f"Anchors' venv: {anchors}. ms per iteration (4 envs x 128 steps; {ITERATIONS} iterations): the median "
             f"over the rounds of each program's fastest of {REPEATS} runs at 2, 4 and 8 update epochs (4 minibatches "
             "each), everything else PureJaxRL's; one epoch is the slope of the fit, the rest of an iteration its "
             "intercept.", "",
             "| program | 2 epochs | 4 epochs | 8 epochs | one epoch | one minibatch step | rest of an iteration |",
             "|---|---|---|---|---|---|---|"]
    for name, f in fits.items():
        ms = f["ms_per_iteration"]
        lines.append(f"| {name} | {ms[2]:.3f} | {ms[4]:.3f} | {ms[8]:.3f} | {f['ms_per_epoch']:.3f} ms | "
                     f"{f['minibatch_step_us']:.0f} us | {f['ms_rest_of_iteration']:.3f} ms |")
    lines += ["", "At the work's 4 epochs, the gap to ours split between the updates and the rest:", "",
              "| peer | iteration / ours' | updates (4 epochs) / ours' | rest / ours' | share of the gap in the updates |",
              "|---|---|---|---|---|"]
    for name in ("PureJaxRL", "Rejax"):
        f = fits[name]
        gap_updates = 4 * (f["ms_per_epoch"] - ours["ms_per_epoch"])
        gap_rest = f["ms_rest_of_iteration"] - ours["ms_rest_of_iteration"]
        f["gap_ms"] = {"updates": gap_updates, "rest": gap_rest}
        lines.append(f"| {name} | {f['ms_per_iteration'][4] / ours['ms_per_iteration'][4]:.2f}x | "
                     f"{f['ms_per_epoch'] / ours['ms_per_epoch']:.2f}x | "
                     f"{f['ms_rest_of_iteration'] / ours['ms_rest_of_iteration']:.2f}x | "
                     f"{100 * gap_updates / (gap_updates + gap_rest):.0f}% |")
    write_json(RESULTS / "bench_peers_split.json", {"rounds": rounds, "fits": fits, "anchors": anchors}, st)
    write_md(RESULTS / "bench_peers_split.md", "\n".join(lines) + "\n", st)


OPS_RUNS = ((2, 4), (4, 4), (4, 2))  # (iterations, update epochs) of the profiled runs: short, since a trace
# keeps a bounded number of events (a 20-iteration trace of the peers held the same count at 2 and 4 epochs)
TRACEME = "--xla_cpu_enable_xprof_traceme=true"


def _trace_ours(folder: str, iterations: int, epochs: int) -> None:
    """`--ops`'s child for ours: PureJaxRL's work at `iterations` and `epochs` on the one-thread pool
    (as the CLI runs one seed), compiled, run once, then run once more under the profiler."""
    import jax

    from ahpso_jax import config, host_devices, training

    cfg = config.load(["algo=ppo", "env=cartpole"] + PUREJAXRL_CARTPOLE +
                      [f"total_timesteps={iterations * 512}", f"ppo.update_epochs={epochs}", "progress=false"])
    host_devices.split_cpu(1)
    trainer = training.make_train(cfg)
    keys = training.seed_keys(cfg)
    compiled = jax.jit(trainer.train).lower(keys).compile(training.compiler_options())
    jax.block_until_ready(compiled(keys))
    jax.profiler.start_trace(folder, create_perfetto_trace=True)
    jax.block_until_ready(compiled(keys))
    jax.profiler.stop_trace()


def op_times(folder: Path) -> dict[str, list[float]]:
    """{operation name less its `.N`: [launches, own microseconds]} summed over a Perfetto trace's thunk events.

    A thunk's own time is its duration less its children's (a while loop's body runs inside it);
    the runtime's and Python's events (names with `::`, `$`, spaces or `end: `) are nesting only."""
    (path,) = folder.rglob("perfetto_trace.json.gz")
    events = [e for e in json.load(gzip.open(path))["traceEvents"] if e.get("ph") == "X" and "dur" in e]
    own: dict[str, list[float]] = {}
    by_thread: dict = {}
    for e in events:
        by_thread.setdefault((e["pid"], e["tid"]), []).append(e)
    for evs in by_thread.values():
        evs.sort(key=lambda e: (e["ts"], -e["dur"]))
        stack: list = []  # [event, time of its children]
        for e in evs + [None]:
            while stack and (e is None or e["ts"] >= stack[-1][0]["ts"] + stack[-1][0]["dur"]):
                done, children = stack.pop()
                name = done["name"]
                if not re.search(r"::|\$|\s|^end:", name):
                    stem = re.sub(r"\.\d+$", "", name)
                    count, us = own.get(stem, [0, 0.0])
                    own[stem] = [count + 1, us + done["dur"] - children]
                if stack:
                    stack[-1][1] += done["dur"]
            if e is not None:
                stack.append([e, 0.0])
    return own


def ops(args, anchors: str, st: dict) -> None:
    """`--ops`: each program's launches (and own time) per operation name, per iteration, from differences
    of the OPS_RUNS profiles (what a run does once, its start and end, cancels): an iteration at 4
    epochs, the work's, is half of 4 iterations less 2; one epoch an eighth of 4 epochs less 2 at 4
    iterations; the rest of an iteration what 4 epochs leave."""
    traces = {}
    with tempfile.TemporaryDirectory() as tmp:
        for iterations, epochs in OPS_RUNS:
            for name in ("ours", "PureJaxRL", "Rejax"):
                folder = Path(tmp) / f"{name}-{iterations}-{epochs}"
                if name == "ours":
                    env = dict(os.environ)
                    env["XLA_FLAGS"] = f"{env.get('XLA_FLAGS', '')} {TRACEME}".strip()
                    subprocess.run([sys.executable, __file__, "--trace-ours", str(folder), str(iterations), str(epochs)],
                                   check=True, capture_output=True, text=True, timeout=900, env=env)
                else:
                    script, extra = (("purejaxrl_anchor.py", [args.purejaxrl, "--update-epochs", str(epochs)])
                                     if name == "PureJaxRL" else ("rejax_anchor.py", ["--epochs", str(epochs)]))
                    run_anchor(args.anchor_python, script, extra + ["--iterations", str(iterations), "--trace",
                                                                    str(folder)], threads=1, xla_flags=TRACEME)
                traces[name, iterations, epochs] = op_times(folder)
                print(name, iterations, "iterations,", epochs, "epochs:",
                      f"{sum(c for c, _ in traces[name, iterations, epochs].values()):.0f} launches", flush=True)
    programs = ("ours", "PureJaxRL", "Rejax")

    def diff(name, a, b, scale):  # {op: [launches, us]} of (run a - run b) / scale
        ops_ = set(traces[(name, *a)]) | set(traces[(name, *b)])
        return {k: [(traces[(name, *a)].get(k, [0, 0.0])[i] - traces[(name, *b)].get(k, [0, 0.0])[i]) / scale
                    for i in (0, 1)] for k in ops_}

    runs = {n: diff(n, (4, 4), (2, 4), 2) for n in programs}  # one iteration at 4 epochs
    epoch = {n: sum(c for c, _ in diff(n, (4, 4), (4, 2), 8).values()) for n in programs}
    total = {n: sum(c for c, _ in runs[n].values()) for n in programs}
    rest = {n: total[n] - 4 * epoch[n] for n in programs}

    def per(name, k, i):
        return runs[name].get(k, [0.0, 0.0])[i]

    names = sorted({k for r in runs.values() for k in r}, key=lambda k: -max(abs(per(n, k, 0)) for n in programs))
    top = [k for k in names if max(abs(per(n, k, 0)) for n in programs) >= 20]
    lines = ["# Operation by operation: PureJaxRL's CartPole work, 1 seed, one-thread pool", "",
             f"Anchors' venv: {anchors}. Each program's compiled operations (XLA:CPU's thunks, named as in the "
             "compiled program less their `.N`: `ynn_fusion` a YNNPACK dot with what XLA fused into it, `dot` one of "
             "Eigen's, `copy` a buffer copy, `while` a loop's own bookkeeping, the rest XLA's fused kernels), from "
             f"profiled runs with `{TRACEME}` at (iterations, update epochs) {', '.join(map(str, OPS_RUNS))}: launches "
             "per iteration at 4 epochs (half of 4 iterations less 2). The trace events cost a few us a launch, so a "
             "profiled run takes ~5-15x an unprofiled one and its times measure the tracing: only the launches are "
             "read (`--split` has the unprofiled times). Operations launched at least 20 times an iteration in some "
             "program:", "",
             "| operation | ours | PureJaxRL | Rejax |", "|---|---|---|---|"]
    for k in top:
        lines.append(f"| `{k}` | " + " | ".join(f"{per(n, k, 0):,.0f}" for n in programs) + " |")
    lines += ["", "All launches an iteration, split as `--split` splits the time (one epoch: an eighth of 4 epochs "
              "less 2, at 4 iterations):", "", "| launches per iteration | ours | PureJaxRL | Rejax |",
              "|---|---|---|---|"]
    for label, row in (("at 4 epochs", total), ("one epoch", epoch), ("the rest of an iteration", rest)):
        lines.append(f"| {label} | " + " | ".join(f"{row[n]:,.0f}" for n in programs) + " |")
    write_json(RESULTS / "bench_peers_ops.json", {"runs": [list(r) for r in OPS_RUNS], "anchors": anchors,
                                                   "launches_per_iteration_by_operation": {
                                                       n: {k: v[0] for k, v in r.items()} for n, r in runs.items()},
                                                   "launches_one_epoch": epoch, "launches_rest": rest,
                                                   "launches_per_iteration": total}, st)
    write_md(RESULTS / "bench_peers_ops.md", "\n".join(lines) + "\n", st)


def versions(python: str) -> str:
    """The anchor venv's versions of what the anchors run on."""
    code = ("import importlib.metadata as m; print(', '.join(f'{p} {m.version(p)}' for p in "
            "('jax', 'jaxlib', 'flax', 'optax', 'gymnax', 'distrax', 'rejax')))")
    return subprocess.run([python, "-c", code], check=True, capture_output=True, text=True).stdout.strip()


def main() -> None:
    if len(sys.argv) == 5 and sys.argv[1] == "--trace-ours":  # --ops's child: trace folder, iterations, epochs
        return _trace_ours(sys.argv[2], int(sys.argv[3]), int(sys.argv[4]))
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--purejaxrl", required=True, help="the purejaxrl/ folder of a PureJaxRL snapshot")
    ap.add_argument("--anchor-python", required=True, help="the interpreter of the anchors' venv")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--split", action="store_true", help="time each at 2, 4 and 8 epochs: updates against the rest")
    ap.add_argument("--ops", action="store_true", help="profile each: its time operation by operation")
    args = ap.parse_args()
    st = stamp()
    if args.split:
        return split(args, versions(args.anchor_python), st)
    if args.ops:
        return ops(args, versions(args.anchor_python), st)
    programs = {
        "ours": lambda: time_training(["env=cartpole"] + PUREJAXRL_CARTPOLE, repeats=REPEATS),
        "PureJaxRL": lambda: purejaxrl_anchor(args.purejaxrl, args.anchor_python, 1),
        "Rejax": lambda: rejax_anchor(args.anchor_python),
        "PureJaxRL, PJRT_NPROC=1": lambda: purejaxrl_anchor(args.purejaxrl, args.anchor_python, 1, threads=1),
        "Rejax, PJRT_NPROC=1": lambda: rejax_anchor(args.anchor_python, threads=1),
    }
    rounds = []
    for r in range(args.rounds):
        rounds.append({})
        for name, run in programs.items():
            res = run()
            final = res.get("final_return", res.get("final_training_return"))
            rounds[-1][name] = {"compile_s": res["compile_s"], "train_s": res["train_s"],
                                "final_return": float(sum(final) / len(final)) if isinstance(final, list) else final}
            print(f"round {r + 1}: {name}: compile {res['compile_s']:.2f} s, train {res['train_s']:.2f} s", flush=True)
    median = {n: {k: statistics.median(rd[n][k] for rd in rounds) for k in ("compile_s", "train_s")}
              for n in programs}
    anchors = versions(args.anchor_python)
    lines = [f"# PPO against its peers on PureJaxRL's CartPole work, 1 seed, {args.rounds} interleaved rounds", "",
             f"Anchors' venv: {anchors}. Each figure: the median over the rounds of the fastest of {REPEATS} runs "
             "of the compiled program; the ratio is the program's train time over ours (above 1: ours is faster).",
             "", "| program | train s (median) | train s per round | compile s (median) | final return | "
             "train time / ours |", "|---|---|---|---|---|---|"]
    for n in programs:
        per_round = ", ".join(f"{rd[n]['train_s']:.2f}" for rd in rounds)
        final = ", ".join(f"{rd[n]['final_return']:.0f}" for rd in rounds)
        ratio = median[n]["train_s"] / median["ours"]["train_s"]
        lines.append(f"| {n} | {median[n]['train_s']:.2f} | {per_round} | {median[n]['compile_s']:.2f} | {final} | "
                     f"{ratio:.2f}x |")
    faster = min(("PureJaxRL", "Rejax"), key=lambda n: median[n]["train_s"])
    faster_1 = min(("PureJaxRL, PJRT_NPROC=1", "Rejax, PJRT_NPROC=1"), key=lambda n: median[n]["train_s"])
    lines += ["", f"The faster peer as a user runs it: {faster}, {median[faster]['train_s'] / median['ours']['train_s']:.2f}x "
              f"ours; on the one-thread pool ours runs one seed on: {faster_1}, "
              f"{median[faster_1]['train_s'] / median['ours']['train_s']:.2f}x ours (the target: 1.5x)."]
    write_json(RESULTS / "bench_peers.json", {"rounds": rounds, "median": median, "anchors": anchors}, st)
    write_md(RESULTS / "bench_peers.md", "\n".join(lines) + "\n", st)


if __name__ == "__main__":
    main()
