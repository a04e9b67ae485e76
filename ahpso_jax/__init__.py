"""ahpso_jax: PPO refined by an adaptive hierarchical particle swarm, in JAX.

Entry points: `python -m ahpso_jax.train key=value ...` (see README and docs/cli.md), and
`ahpso_jax.load_policy(run_dir)` for a trained policy as a numpy callable,
`ahpso_jax.evaluate_run(run_dir, **env_options)` for every seed's returns on the
task or a perturbed one (`ahpso_jax.envs.make`'s options).
"""

__version__ = "0.1.0"


def load_policy(run_dir, seed_index: int = 0):
    """See `ahpso_jax.policy.load_policy` (imported lazily: it pulls in JAX)."""
    from ahpso_jax.policy import load_policy as _load_policy

    return _load_policy(run_dir, seed_index)


def evaluate_run(run_dir, episodes: int = 32, seed: int = 0, **env_options):
    """See `ahpso_jax.policy.evaluate_run` (imported lazily: it pulls in JAX)."""
    from ahpso_jax.policy import evaluate_run as _evaluate_run

    return _evaluate_run(run_dir, episodes, seed, **env_options)


__all__ = ["load_policy", "evaluate_run", "__version__"]
