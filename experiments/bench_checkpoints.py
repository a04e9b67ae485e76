"""What checkpoints cost: the default interval against none, side by side.

`python experiments/bench_checkpoints.py [--repeats 2] [key=value ...]` (default: `env=inverted_pendulum`, the
README's main command) trains the same config with `checkpoint_every=0` (one call, no checkpoints) and with the
default (a checkpoint every tenth of the run), interleaved, `--repeats` times each, through the CLI, and reports
train time (summary.json's `train_time_s`: the chunks, the checkpoints and the metrics written between them) and
wall-clock. Writes `results/bench_checkpoints.md`.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent


def train(args: list[str], run_dir: Path) -> dict:
    subprocess.run([sys.executable, "-m", "ahpso_jax.train", *args, f"run_dir={run_dir}", "progress=false"],
                   check=True, capture_output=True, text=True)
    return json.loads((run_dir / "summary.json").read_text())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("overrides", nargs="*", default=["env=inverted_pendulum"])
    opts = parser.parse_args()
    variants = {"no checkpoints (checkpoint_every=0)": ["checkpoint_every=0"], "default interval": []}
    results = {name: [] for name in variants}
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(opts.repeats):
            for name, extra in variants.items():
                s = train(opts.overrides + extra, Path(tmp) / f"{r}-{len(results[name])}-{extra}")
                results[name].append(s)
                print(f"{name}: train {s['train_time_s']:.2f} s, wall {s['wall_time_s']:.2f} s, "
                      f"{s['segments_per_chunk']} segments per chunk", flush=True)
    base = min(s["train_time_s"] for s in results["no checkpoints (checkpoint_every=0)"])
    lines = [f"# Checkpoint overhead: `{' '.join(opts.overrides)}`", "",
             f"`python experiments/bench_checkpoints.py {' '.join(opts.overrides)}`; {opts.repeats} interleaved runs "
             f"each, through the CLI; best of them.", "",
             "| | segments per chunk | train s (best) | train s (all) | wall s (best) | overhead on train |",
             "|---|---|---|---|---|---|"]
    for name, runs in results.items():
        best = min(s["train_time_s"] for s in runs)
        all_runs = ", ".join(f"{s['train_time_s']:.2f}" for s in runs)
        lines.append(f"| {name} | {runs[0]['segments_per_chunk']} | {best:.2f} | {all_runs} | "
                     f"{min(s['wall_time_s'] for s in runs):.2f} | {100 * (best / base - 1):+.1f}% |")
    out = HERE / "results" / "bench_checkpoints.md"
    out.write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
