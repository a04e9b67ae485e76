"""ahpso_jax: PPO refined by an adaptive hierarchical particle swarm, in JAX.

Entry points: `python -m ahpso_jax.train key=value ...` (see README), and
`ahpso_jax.load_policy(run_dir)` for a trained policy as a numpy callable.
"""

__version__ = "0.1.0"


def load_policy(run_dir, seed_index: int = 0):
    """See `ahpso_jax.policy.load_policy` (imported lazily: it pulls in JAX)."""
    from ahpso_jax.policy import load_policy as _load_policy

    return _load_policy(run_dir, seed_index)


__all__ = ["load_policy", "__version__"]
