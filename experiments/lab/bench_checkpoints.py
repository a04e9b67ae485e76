"""What checkpoints cost: the default interval against none, side by side.

`python experiments/lab/bench_checkpoints.py [--repeats 3] [--out NAME] [key=value ...]` (default:
`env=inverted_pendulum`, the README's main command) trains the same config with `checkpoint_every=0` (no
checkpoints), with the default (one checkpoint after each minute of training: none in a shorter run) and with
a checkpoint every tenth of the run (the default before), interleaved, `--repeats` times each, through the CLI,
and reports train time (summary.json's `train_time_s`: the calls of the chunk program, the checkpoints and the
metrics written between them), wall-clock, and whether the runs' metrics and params are the same. Writes
`results/<NAME>.md` (default `bench_checkpoints`).
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # experiments/: common.py, bench_ppo.py
from common import RESULTS, stamp, write_md  # noqa: E402

import argparse
import csv
import json
import subprocess
import tempfile



def train(args: list[str], run_dir: Path) -> dict:
    subprocess.run([sys.executable, "-m", "ahpso_jax.train", *args, f"run_dir={run_dir}", "progress=false"],
                   check=True, capture_output=True, text=True)
    summary = json.loads((run_dir / "summary.json").read_text())
    rows = [{k: v for k, v in r.items() if k != "wall_time_s"} for r in csv.DictReader(open(run_dir / "metrics.csv"))]
    summary["result"] = (rows, (run_dir / "params.msgpack").read_bytes())
    return summary


def tenth_of_the_run(overrides: list[str]) -> int:
    from ahpso_jax import config
    from ahpso_jax.algos import registry
    from ahpso_jax.training import sizes

    cfg = config.load(overrides)
    segments = sizes(cfg)[0] // registry.get(cfg.algo).iterations_per_segment(cfg)
    return -(-segments // 10)


def main() -> None:
    s = stamp()  # the code as it is when the run starts
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--out", default="bench_checkpoints")
    parser.add_argument("overrides", nargs="*", default=["env=inverted_pendulum"])
    opts = parser.parse_args()
    tenth = tenth_of_the_run(opts.overrides)
    variants = {"no checkpoints (checkpoint_every=0)": ["checkpoint_every=0"], "default (one a minute)": [],
                f"a tenth of the run (checkpoint_every={tenth})": [f"checkpoint_every={tenth}"]}
    results = {name: [] for name in variants}
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(opts.repeats):
            for name, extra in variants.items():
                s = train(opts.overrides + extra, Path(tmp) / f"{r}-{len(results[name])}-{extra}")
                results[name].append(s)
                print(f"{name}: train {s['train_time_s']:.2f} s, wall {s['wall_time_s']:.2f} s", flush=True)
    reference = results["no checkpoints (checkpoint_every=0)"]
    base = min(s["train_time_s"] for s in reference)
    import jax

    lines = [f"# Checkpoint overhead: `{' '.join(opts.overrides)}`", "",
             f"`python experiments/lab/bench_checkpoints.py --out {opts.out} {' '.join(opts.overrides)}`; {opts.repeats} "
             f"interleaved runs each, through the CLI; best of them. jax {jax.__version__}, "
             f"{__import__('datetime').date.today().isoformat()}.", "",
             "| | train s (best) | train s (all) | wall s (best) | overhead on train | numbers as with none |",
             "|---|---|---|---|---|---|"]
    for name, runs in results.items():
        best = min(s["train_time_s"] for s in runs)
        all_runs = ", ".join(f"{s['train_time_s']:.2f}" for s in runs)
        same = all(s["result"] == reference[0]["result"] for s in runs)
        lines.append(f"| {name} | {best:.2f} | {all_runs} | {min(s['wall_time_s'] for s in runs):.2f} | "
                     f"{100 * (best / base - 1):+.1f}% | {'bit for bit' if same else 'DIFFER'} |")
    write_md(RESULTS / f"{opts.out}.md", "\n".join(lines), s)


if __name__ == "__main__":
    main()
