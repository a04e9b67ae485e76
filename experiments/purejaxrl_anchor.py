"""Time PureJaxRL's own CartPole PPO, unchanged, from a snapshot of its repository (the anchor).

    python experiments/purejaxrl_anchor.py /path/to/purejaxrl/purejaxrl [--seeds 1]

Imports `ppo.py` from the given folder (it needs `distrax` and `gymnax` in the
running interpreter: `experiments/bench_ppo.py --purejaxrl DIR --purejaxrl-python PY`
runs this file under another venv), builds its `__main__` config with DEBUG off,
and prints one JSON line: compile and train seconds, and the mean of each seed's
returns over its last 10 iterations' finished episodes. Nothing of PureJaxRL's is copied here.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import jax
import numpy as np

CONFIG = {  # purejaxrl/ppo.py, __main__, as published (DEBUG off)
    "LR": 2.5e-4, "NUM_ENVS": 4, "NUM_STEPS": 128, "TOTAL_TIMESTEPS": 5e5, "UPDATE_EPOCHS": 4,
    "NUM_MINIBATCHES": 4, "GAMMA": 0.99, "GAE_LAMBDA": 0.95, "CLIP_EPS": 0.2, "ENT_COEF": 0.01, "VF_COEF": 0.5,
    "MAX_GRAD_NORM": 0.5, "ACTIVATION": "tanh", "ENV_NAME": "CartPole-v1", "ANNEAL_LR": True, "DEBUG": False,
}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("folder", help="the purejaxrl/ folder of a PureJaxRL snapshot (holds ppo.py and wrappers.py)")
    ap.add_argument("--seeds", type=int, default=1)
    ap.add_argument("--num-envs", type=int, default=CONFIG["NUM_ENVS"], help="NUM_ENVS (the rest as published)")
    ap.add_argument("--update-epochs", type=int, default=CONFIG["UPDATE_EPOCHS"],
                    help="UPDATE_EPOCHS (bench_peers.py --split varies it to split the time)")
    ap.add_argument("--repeats", type=int, default=1, help="runs of the compiled program; the fastest is reported")
    ap.add_argument("--iterations", type=int, help="NUM_UPDATES (TOTAL_TIMESTEPS set to match; default as published)")
    ap.add_argument("--trace", help="profile one more run into this folder (jax.profiler, with a Perfetto trace)")
    args = ap.parse_args()
    sys.path.insert(0, args.folder)
    from ppo import make_train  # noqa: E402  (PureJaxRL's, from the snapshot)

    config = dict(CONFIG, NUM_ENVS=args.num_envs, UPDATE_EPOCHS=args.update_epochs)
    if args.iterations:
        config["TOTAL_TIMESTEPS"] = args.iterations * args.num_envs * CONFIG["NUM_STEPS"]
    train = make_train(config)
    fn = jax.jit(train) if args.seeds == 1 else jax.jit(jax.vmap(train))
    rng = jax.random.PRNGKey(30)
    keys = rng if args.seeds == 1 else jax.random.split(rng, args.seeds)
    t0 = time.perf_counter()
    compiled = fn.lower(keys).compile()
    compile_s = time.perf_counter() - t0
    runs = []
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        out = jax.block_until_ready(compiled(keys))
        runs.append(time.perf_counter() - t0)
    train_s = min(runs)
    if args.trace:
        jax.profiler.start_trace(args.trace, create_perfetto_trace=True)
        out = jax.block_until_ready(compiled(keys))
        jax.profiler.stop_trace()
    m = out["metrics"]
    ended, ret = np.asarray(m["returned_episode"]), np.asarray(m["returned_episode_returns"])
    axis = (-3, -2, -1)  # [..., updates, steps, envs] -> the last 10 updates
    last = (ret[..., -10:, :, :] * ended[..., -10:, :, :]).sum(axis) / np.maximum(ended[..., -10:, :, :].sum(axis), 1)
    print(json.dumps({"compile_s": compile_s, "train_s": train_s, "train_s_runs": runs, "seeds": args.seeds,
                      "final_training_return": np.atleast_1d(last).tolist(), "jax": jax.__version__}))


if __name__ == "__main__":
    main()
