"""PPO against its peers on the same work: ours, PureJaxRL's own `ppo.py` and Rejax's PPO, interleaved.

    python experiments/bench_peers.py --purejaxrl SNAPSHOT/purejaxrl --anchor-python VENV/bin/python
    python experiments/bench_peers.py ... --rounds 3    # rounds of the three, interleaved (default 3)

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
"""

from __future__ import annotations

import argparse
import statistics
import subprocess

from bench_ppo import PUREJAXRL_CARTPOLE, REPEATS, purejaxrl_anchor, run_anchor, time_training
from common import RESULTS, stamp, write_json, write_md


def rejax_anchor(python: str, threads: int | None = None) -> dict:
    """Rejax's PPO on PureJaxRL's work, timed by `rejax_anchor.py` in a subprocess under `python`."""
    return run_anchor(python, "rejax_anchor.py", [], threads)


def versions(python: str) -> str:
    """The anchor venv's versions of what the anchors run on."""
    code = ("import importlib.metadata as m; print(', '.join(f'{p} {m.version(p)}' for p in "
            "('jax', 'jaxlib', 'flax', 'optax', 'gymnax', 'distrax', 'rejax')))")
    return subprocess.run([python, "-c", code], check=True, capture_output=True, text=True).stdout.strip()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--purejaxrl", required=True, help="the purejaxrl/ folder of a PureJaxRL snapshot")
    ap.add_argument("--anchor-python", required=True, help="the interpreter of the anchors' venv")
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args()
    st = stamp()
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
