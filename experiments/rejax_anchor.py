"""Time Rejax's PPO (the package, pinned, unchanged) on PureJaxRL's CartPole work (the second anchor).

    python experiments/rejax_anchor.py [--repeats 3]

Runs under an interpreter with `rejax` installed (`experiments/bench_peers.py --anchor-python PY`
runs this file under another venv). Rejax's PPO gets PureJaxRL's `ppo.py` values wherever Rejax
has the key: CartPole-v1, 4 envs x 128 steps, 4 epochs of 4 minibatches, 499,712 env steps (976
iterations, PureJaxRL's NUM_UPDATES), lr 2.5e-4, gamma 0.99, GAE 0.95, clip 0.2, entropy 0.01,
value 0.5, global-norm clip 0.5, 2 x 64 tanh actor and critic. The differences: Rejax's learning
rate is constant (PureJaxRL anneals it to 0); Rejax's value loss is its own (clipped, as
PureJaxRL's). The timed program is Rejax's `train` with its evaluation callback replaced by one
that plays nothing (a field of Rejax's config: PureJaxRL's `train` evaluates nothing either); the
final policy is then scored apart, untimed, with Rejax's own `evaluate` (128 episodes). Prints one
JSON line: compile and train seconds and that final return. Nothing of Rejax's is copied here.
"""

from __future__ import annotations

import argparse
import json
import time
from importlib.metadata import version

import jax
import numpy as np

STEPS = 976 * 4 * 128  # PureJaxRL's NUM_UPDATES x NUM_ENVS x NUM_STEPS for TOTAL_TIMESTEPS 5e5
CONFIG = {"env": "CartPole-v1", "num_envs": 4, "num_steps": 128, "num_epochs": 4, "num_minibatches": 4,
          "total_timesteps": STEPS, "eval_freq": STEPS, "skip_initial_evaluation": True, "learning_rate": 2.5e-4,
          "max_grad_norm": 0.5, "gamma": 0.99, "gae_lambda": 0.95, "clip_eps": 0.2, "ent_coef": 0.01,
          "vf_coef": 0.5, "agent_kwargs": {"hidden_layer_sizes": (64, 64), "activation": "tanh"}}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=1, help="runs of the compiled program; the fastest is reported")
    ap.add_argument("--epochs", type=int, default=CONFIG["num_epochs"],
                    help="num_epochs (bench_peers.py --split varies it to split the time)")
    ap.add_argument("--iterations", type=int, help="iterations of 4 x 128 env steps (default: PureJaxRL's 976)")
    ap.add_argument("--trace", help="profile one more run into this folder (jax.profiler, with a Perfetto trace)")
    args = ap.parse_args()
    import rejax
    from rejax.evaluate import evaluate

    config = dict(CONFIG, num_epochs=args.epochs)
    if args.iterations:
        config.update(total_timesteps=args.iterations * 4 * 128, eval_freq=args.iterations * 4 * 128)
    algo = rejax.PPO.create(**config)
    algo = algo.replace(eval_callback=lambda algo, ts, rng: jax.numpy.zeros(()))  # the timed program trains only
    key = jax.random.PRNGKey(30)
    t0 = time.perf_counter()
    compiled = jax.jit(algo.train).lower(key).compile()
    compile_s = time.perf_counter() - t0
    runs = []
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        ts, _ = jax.block_until_ready(compiled(key))
        runs.append(time.perf_counter() - t0)
    if args.trace:
        jax.profiler.start_trace(args.trace, create_perfetto_trace=True)
        ts, _ = jax.block_until_ready(compiled(key))
        jax.profiler.stop_trace()
    _, returns = evaluate(algo.make_act(ts), jax.random.PRNGKey(0), algo.env, algo.env_params, 128,
                          algo.env_params.max_steps_in_episode)
    print(json.dumps({"compile_s": compile_s, "train_s": min(runs), "train_s_runs": runs,
                      "final_return": float(np.mean(returns)), "rejax": version("rejax"), "jax": jax.__version__}))


if __name__ == "__main__":
    main()
