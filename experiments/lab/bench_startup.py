"""What a user waits for: the main job's whole process, first run and again, and where its compile goes.

    python experiments/lab/bench_startup.py [--runs 3] [key=value ...]      # default: env=inverted_pendulum

1. Whole process, through the CLI (`python -m ahpso_jax.train ...`, as `scripts/train.sh` runs it after
   set-up): `--runs` times with a fresh, empty compilation cache (a first run), and `--runs` times
   again on the cache the first of them filled (a second run of the same command). Also the same
   with `compile_cache=false`. Medians of wall-clock, summary.json's `compile_time_s` and
   `train_time_s`; "other" is the rest (imports, config, the run directory, the plot).
2. The first compile, program by program, in this process with no cache: the time to trace and
   lower each program (`jax.jit(f).lower`) and to compile it (`.compile`): the init, the chunk
   program, the final evaluation. Tracing is paid again on a cached run; compiling is not.

Writes `results/bench_startup.md` (other overrides than the default: `bench_startup_<overrides>.md`,
e.g. `bench_startup_algo-ppo.md`).

    python experiments/lab/bench_startup.py --parts [key=value ...]

3. Where the chunk program's compile goes: (2) for the config as given and with the swarm's parts
   taken away one at a time (`swarm.critic_update=false`: no critic episodes or steps; and
   `swarm.iterations=0`: no phase, PPO's segments and the periodic evaluation alone), each in a
   child process, `--runs` rounds interleaved, medians. Writes `results/bench_startup_parts.md`.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # experiments/: common.py, bench_ppo.py
from common import RESULTS, stamp, write_md  # noqa: E402

import argparse
import datetime
import json
import statistics
import subprocess
import tempfile
import time



def cli_run(overrides: list[str], run_dir: Path, cache: Path | None) -> dict:
    env = {k: v for k, v in __import__("os").environ.items() if not k.startswith("JAX_COMPILATION_CACHE")}
    args = overrides + [f"run_dir={run_dir}", "progress=false"]
    args += [f"compile_cache={cache}"] if cache is not None else ["compile_cache=false"]
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "ahpso_jax.train", *args], check=True, capture_output=True, text=True,
                   env=env)
    wall = time.perf_counter() - t0
    s = json.loads((run_dir / "summary.json").read_text())
    return {"wall": wall, "compile": s["compile_time_s"], "train": s["train_time_s"],
            "other": wall - s["compile_time_s"] - s["train_time_s"]}


def profile(overrides: list[str]) -> list[tuple[str, float, float]]:
    """(program, trace + lower s, compile s) of a run's programs, in this process, no cache."""
    from ahpso_jax import config, host_devices

    cfg = config.load(overrides + ["progress=false"])
    host_devices.split_cpu(cfg.num_seeds)
    import jax
    import jax.numpy as jnp

    from ahpso_jax.training import compiler_options, make_train, seed_keys

    options = compiler_options()
    t0 = time.perf_counter()
    trainer = make_train(cfg)
    keys = seed_keys(cfg)
    rows = [("make_train (the env, the networks)", time.perf_counter() - t0, 0.0)]

    def timed(name, f, *args, **jit):
        t = time.perf_counter()
        lowered = jax.jit(f, **jit).lower(*args)
        t_lower = time.perf_counter() - t
        t = time.perf_counter()
        compiled = lowered.compile(options)
        rows.append((name, t_lower, time.perf_counter() - t))
        return compiled

    carry = timed("init", trainer.init, keys)(keys)
    i32 = jnp.int32(0)
    timed("chunk program", trainer.run_chunk, carry, i32, i32, donate_argnums=0)
    timed("final evaluation", trainer.finish, carry, keys)
    return rows


PARTS = {"the main job": [], "no critic episodes or steps": ["swarm.critic_update=false"],
         "no phase (PPO and the periodic evaluation)": ["swarm.iterations=0"]}


def parts(overrides: list[str], runs: int, s: dict) -> None:
    """(3): the programs of the config and of its PARTS variants, each profiled in a child process."""
    import jax

    times = {name: [] for name in PARTS}
    for _ in range(runs):
        for name, extra in PARTS.items():
            out = subprocess.run([sys.executable, __file__, "--profile-only", *overrides, *extra], check=True,
                                 capture_output=True, text=True, timeout=1800)
            times[name].append(json.loads(out.stdout.strip().splitlines()[-1]))
            print(name, times[name][-1], flush=True)
    programs = [p for p, _, _ in times["the main job"][0]]
    command = " ".join(["python experiments/lab/bench_startup.py --parts", f"--runs {runs}"] + overrides)
    lines = [f"# Where the chunk program's compile goes: `{' '.join(overrides)}`", "",
             f"`{command}`; jax {jax.__version__}, {datetime.date.today().isoformat()}. Each variant's programs "
             f"traced, lowered and compiled in a child process with no cache, {runs} rounds interleaved; medians "
             "(trace + lower s / compile s).", "",
             "| variant | " + " | ".join(programs) + " |", "|---|" + "---|" * len(programs)]
    for name in PARTS:
        cells = []
        for i in range(len(programs)):
            lower = statistics.median(r[i][1] for r in times[name])
            comp = statistics.median(r[i][2] for r in times[name])
            cells.append(f"{lower:.1f} / {comp:.1f}")
        lines.append(f"| {name} ({' '.join(PARTS[name]) or 'as given'}) | " + " | ".join(cells) + " |")
    write_md(RESULTS / "bench_startup_parts.md", "\n".join(lines) + "\n", s)


def main() -> None:
    s = stamp()  # the code as it is when the run starts
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--parts", action="store_true", help="(3): where the chunk program's compile goes")
    parser.add_argument("--profile-only", action="store_true", help=argparse.SUPPRESS)  # (3)'s child
    parser.add_argument("overrides", nargs="*", default=["env=inverted_pendulum"])
    opts = parser.parse_args()
    if opts.profile_only:
        print(json.dumps(profile(opts.overrides)))
        return
    if opts.parts:
        return parts(opts.overrides, opts.runs, s)
    results = {"first run (empty cache)": [], "second run (cached)": [], "compile_cache=false": []}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for r in range(opts.runs):
            cache = tmp / f"cache-{r}"
            results["first run (empty cache)"].append(cli_run(opts.overrides, tmp / f"first-{r}", cache))
            results["second run (cached)"].append(cli_run(opts.overrides, tmp / f"second-{r}", tmp / "cache-0"))
            results["compile_cache=false"].append(cli_run(opts.overrides, tmp / f"off-{r}", None))
            print({k: v[-1] for k, v in results.items()}, flush=True)
    rows = profile(opts.overrides)
    import jax

    command = " ".join(["python experiments/lab/bench_startup.py", f"--runs {opts.runs}"] + opts.overrides)
    lines = [f"# Start-up: `{' '.join(opts.overrides)}`", "",
             f"`{command}`; jax {jax.__version__}, {datetime.date.today().isoformat()}. Whole process through the "
             f"CLI, median of {opts.runs} runs each, interleaved.", "",
             "| | wall s | compile s | train s | other s (imports, files, plot) | all walls |", "|---|---|---|---|---|---|"]
    for name, runs in results.items():
        med = {k: statistics.median(r[k] for r in runs) for k in ("wall", "compile", "train", "other")}
        lines.append(f"| {name} | {med['wall']:.1f} | {med['compile']:.1f} | {med['train']:.1f} | {med['other']:.1f} | "
                     + ", ".join(f"{r['wall']:.1f}" for r in runs) + " |")
    lines += ["", "The first compile, program by program (this process, no cache):", "",
              "| program | trace + lower s | compile s |", "|---|---|---|"]
    lines += [f"| {name} | {lower:.1f} | {compile_s:.1f} |" for name, lower, compile_s in rows]
    name = "bench_startup" + "".join("_" + o.replace("=", "-").replace("/", "-") for o in opts.overrides
                                     if o != "env=inverted_pendulum")
    write_md(RESULTS / f"{name}.md", "\n".join(lines), s)


if __name__ == "__main__":
    main()
