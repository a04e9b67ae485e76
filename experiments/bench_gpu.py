"""The GPU table: one script, a few minutes on one GPU, of what the CPU tables measure.

    pip install -e ".[cuda12,test]"        # on the GPU machine (CUDA 12, Linux x86_64)
    python experiments/bench_gpu.py --purejaxrl SNAPSHOT/purejaxrl --purejaxrl-python VENV/bin/python
    python experiments/bench_gpu.py --quick                 # tiny sizes: checks the script runs (any backend)

Prints and writes `results/bench_gpu_<backend>.md` (`--quick`: `_quick.md`; `--out FILE`: there
instead; CI runs `--quick --out` a temporary file on its CPU, so the script cannot rot unseen):

1. PureJaxRL's work (`preset=purejaxrl_cartpole`, one seed), ours against PureJaxRL's own `ppo.py`
   (unchanged, from a snapshot, `purejaxrl_anchor.py`), at 4 envs and at 2,048 (the budget kept:
   fewer iterations at 2,048): train seconds, fastest of `bench_ppo.REPEATS`;
2. 64 seeds of the default cartpole run (`algo=ppo`, and `algo=ahpso_ppo`), one program each;
3. one swarm phase on the inverted pendulum (AHPSO-PPO's defaults), seconds;
4. the backend-sensitive tests: `tests/test_kernels.py` (no CPU form traced for this backend, one
   policy everywhere, jvp) and the bit-identity tests (`test_training.py`'s run cut, the seed
   invariance of `deterministic_batching`); `--quick`: `tests/test_kernels.py` only.

The timings are of this machine's default backend; the CPU figures beside them are in
docs/performance.md.
"""

from __future__ import annotations

import argparse
import datetime
import subprocess
import sys
from pathlib import Path

import jax

import bench_ppo
from common import RESULTS, stamp, write_md

HERE = Path(__file__).resolve().parent
TESTS = ["tests/test_kernels.py", "tests/test_training.py::test_a_seeds_numbers_do_not_depend_on_how_the_run_is_cut",
         "tests/test_seed_invariance.py"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--purejaxrl", help="the purejaxrl/ folder of a PureJaxRL snapshot")
    ap.add_argument("--purejaxrl-python", default=sys.executable)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--out", type=Path, help="the Markdown file to write (default: results/bench_gpu_<backend>.md)")
    args = ap.parse_args()
    st = stamp()  # the code as it is when the run starts
    backend = jax.default_backend()
    small = ["total_timesteps=20480"] if args.quick else []
    rows = []
    for envs in (4, 2048):
        ours = bench_ppo.time_training(["preset=purejaxrl_cartpole", f"ppo.num_envs={envs}"] + small
                                       + (["ppo.num_envs=4"] if args.quick and envs > 4 else []))
        theirs = (bench_ppo.purejaxrl_anchor(args.purejaxrl, args.purejaxrl_python, 1, num_envs=envs)
                  if args.purejaxrl else None)
        played = f"{envs} (--quick: 4)" if args.quick and envs > 4 else f"{envs}"
        rows.append((f"PureJaxRL's work, {played} envs, 1 seed: train s", f"{ours['train_s']:.2f}",
                     f"{theirs['train_s']:.2f}" if theirs else "not run (--purejaxrl)"))
    seeds = 4 if args.quick else 64
    for algo in ("ppo", "ahpso_ppo"):
        r = bench_ppo.time_training([f"algo={algo}", "env=cartpole", f"num_seeds={seeds}"] + small)
        rows.append((f"{algo}, cartpole defaults, {seeds} seeds: compile s, train s, env steps/s",
                     f"{r['compile_s']:.1f}, {r['train_s']:.2f}, {r['env_steps_per_s']:,.0f}", ""))
    phase = ["algo=ahpso_ppo", "env=inverted_pendulum", "total_timesteps=10240", "ppo.num_envs=64",
             "ppo.num_steps=32"] + (["swarm.iterations=2", "swarm.num_particles=4"] if args.quick else [])
    with_swarm = bench_ppo.time_training(phase)
    without = bench_ppo.time_training(phase + ["swarm.iterations=0"])
    rows.append(("one inverted-pendulum swarm phase (the run minus the run without it): s",
                 f"{with_swarm['train_s'] - without['train_s']:.2f}", ""))
    # --quick: the kernels' tests only (the CI that runs it has just run the whole suite on this backend)
    tests = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                            *(TESTS[:1] if args.quick else TESTS)],
                           cwd=HERE.parent, capture_output=True, text=True)
    rows.append(("backend-sensitive tests", tests.stdout.strip().splitlines()[-1], ""))
    device = jax.devices()[0]
    lines = [f"# GPU table: {backend} ({getattr(device, 'device_kind', device.platform)})", "",
             f"`python experiments/bench_gpu.py{' --quick' if args.quick else ''}`; jax {jax.__version__}, "
             f"{datetime.date.today().isoformat()}.", "", "| | ours | PureJaxRL's own |", "|---|---|---|"]
    lines += [f"| {a} | {b} | {c} |" for a, b, c in rows]
    write_md(args.out or RESULTS / f"bench_gpu_{backend}{'_quick' if args.quick else ''}.md", "\n".join(lines), st)
    if "passed" not in rows[-1][1] or "failed" in rows[-1][1] or "error" in rows[-1][1]:
        sys.exit(f"bench_gpu: the backend-sensitive tests did not pass: {rows[-1][1]}")


if __name__ == "__main__":
    main()
