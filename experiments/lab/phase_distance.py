"""How far does a swarm phase move the actor, and is it searching or drifting at the speed limit?

    python experiments/lab/phase_distance.py [--phases 32]

Trains PPO on cartpole (defaults, 1 seed) to get a learnt actor and takes a
fresh one too. From each, runs `--phases` hybrid swarm phases (Table 1,
`swarm.*` defaults: v_max 0.05, sigma 0.1) with and without the Cauchy
mutation (sigma = 0), and reports the distance of gbest from the PPO actor
(L2 and max-abs, in parameter units), the share of velocity components at the
+-v_max clamp after the phase, and the phase's fitness gain. Saves
experiments/results/phase_distance.md. docs/ahpso.md quotes it where it
explains why Adam's moments are kept.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # experiments/: common.py, bench_ppo.py
from common import RESULTS, stamp, write_md  # noqa: E402

import argparse

from ahpso_jax import host_devices

host_devices.split_cpu()

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
from jax.flatten_util import ravel_pytree  # noqa: E402

from ahpso_jax import config, training  # noqa: E402
from ahpso_jax.algos import hybrid, networks  # noqa: E402


def main():
    s = stamp()  # the code as it is when the run starts
    ap = argparse.ArgumentParser()
    ap.add_argument("--phases", type=int, default=32)
    args = ap.parse_args()
    cfg = config.load(["env=cartpole", "algo=ppo", "progress=false"])
    trainer = training.make_train(cfg)
    state, _, final = jax.jit(trainer.train)(training.seed_keys(cfg))
    learnt = jax.tree.map(lambda x: x[0], trainer.params_of(state)["actor"])
    env = training.make_env(cfg)
    fresh = networks.make_actor(env, cfg.network).init(jax.random.PRNGKey(0), jnp.zeros(env.obs_size))
    lines = [f"# Swarm phase distance: cartpole, Table 1 (20 particles x 20 iterations), v_max "
             f"{cfg.swarm.v_max}, {args.phases} phases per row", "",
             "| actor | sigma | L2 distance gbest - actor, median [max] | max-abs distance, median [max] | "
             "velocity components at the v_max clamp | phases with a mutation | gain (return), median [max] |",
             "|---|---|---|---|---|---|---|"]
    for label, actor in (("fresh", fresh), (f"learnt (PPO defaults, final {float(np.mean(final)):.0f})", learnt)):
        x0 = ravel_pytree(actor)[0]
        for sigma in (cfg.swarm.sigma, 0.0):
            hcfg = config.load(["env=cartpole", "algo=ahpso_ppo", "swarm.scale=absolute", f"swarm.sigma={sigma}"])
            init, _, phase = hybrid.make_hybrid(env, hcfg, 10)
            start = init(jax.random.PRNGKey(0))
            params = {**start.ppo.params, "actor": actor}
            keys = jax.random.split(jax.random.PRNGKey(1), args.phases)
            result = jax.jit(jax.vmap(lambda k: phase(params, start.critic_opt_state, k)))(keys)
            metrics, swarm_state, history = result.metrics, result.swarm, result.history
            flat = jax.vmap(lambda p: ravel_pytree(p)[0])(result.params["actor"])
            d2 = np.linalg.norm(np.asarray(flat - x0), axis=1)
            dinf = np.abs(np.asarray(flat - x0)).max(axis=1)
            at_clamp = float(np.mean(np.isclose(np.abs(np.asarray(swarm_state.velocities)), hcfg.swarm.v_max)))
            mutated = float(np.mean(np.asarray(history["mutated"]).any(axis=1)))
            gain = np.asarray(metrics["swarm_gain"])
            lines.append(f"| {label} | {sigma} | {np.median(d2):.3g} [{d2.max():.3g}] | {np.median(dinf):.3g} "
                         f"[{dinf.max():.3g}] | {at_clamp:.0%} | {mutated:.0%} | {np.median(gain):.3g} [{gain.max():.3g}] |")
    lines += ["", f"Actor: {x0.shape[0]} parameters. Without the mutation a coordinate can move at most "
              f"{hcfg.swarm.iterations} x v_max = {hcfg.swarm.iterations * hcfg.swarm.v_max:g} in a phase."]
    md = "\n".join(lines) + "\n"
    write_md(RESULTS / "phase_distance.md", md, s)


if __name__ == "__main__":
    main()
