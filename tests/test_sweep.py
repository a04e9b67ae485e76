"""Vmapped sweeps (`sweep.<key>=[...]`): bad keys refused, every sweepable key changes the run, and a swept
row is the plain run with that value, bit for bit."""

import csv
import json

import jax
import pytest
from omegaconf import OmegaConf

from ahpso_jax import config, sweep, training
from ahpso_jax.train import main

TINY_PPO = ["env=cartpole", "total_timesteps=2048", "ppo.num_envs=16", "ppo.num_steps=32", "eval_episodes=2",
            "progress=false", "deterministic_batching=true"]


@pytest.mark.parametrize("args, message", [
    (["sweep.ppo.num_envs=[4,8]"], "sweep.ppo.num_envs: ppo.num_envs changes array shapes"),
    (["sweep.network.actor_hidden=[[32],[64]]"], "network.actor_hidden changes array shapes"),
    (["sweep.swarm.num_particles=[10,20]"], "swarm.num_particles changes array shapes"),
    (["sweep.ppo.anneal_lr=[true,false]"], "ppo.anneal_lr is not a numeric hyperparameter"),
    (["algo=ppo", "sweep.swarm.sigma=[0.1,0.2]"], "swarm.sigma is not read by algo=ppo"),
    (["swarm.method=pso", "sweep.swarm.w_max=[0.9]"], "not read by algo=ahpso_ppo with swarm.method=pso"),
    (["sweep.ppo.lrr=[1e-3]"], "unknown key 'ppo.lrr'"),
    (["sweep.ppo.lr=3e-4"], "must be a non-empty list of numbers"),
    (["sweep.ppo.lr=[]"], "must be a non-empty list of numbers"),
    (["sweep.swarm.stagnation_limit=[2.5]"], "must be a non-empty list of integers"),
    (["sweep.ppo.lr=[1e-3,1e-3]"], "repeats a value"),
    (["sweep.ppo.lr=[1e-3,-1]"], "the grid point ppo.lr=-1 is not valid: ppo.lr=-1.0 must be > 0"),
    (["sweep.swarm.w_min=[0.2,0.95]"], "swarm.w_min=0.95 must be <= swarm.w_max=0.9"),
    (["sweep=[1]"], "sweep takes one key at a time"),
])
def test_bad_sweeps_are_refused_in_one_line(args, message, capsys):
    assert main(args) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1, err


def test_grid_is_the_product_first_key_slowest_and_rows_are_setting_major():
    cfg = config.load(["num_seeds=2", "sweep.ppo.lr=[1e-4,1e-3]", "sweep.swarm.sigma=[0.1,0.2,0.3]"])
    grid = sweep.sweep_grid(cfg)
    assert grid == [{"ppo.lr": a, "swarm.sigma": b} for a in (1e-4, 1e-3) for b in (0.1, 0.2, 0.3)]
    values = sweep.row_values(cfg)
    assert values["ppo.lr"].tolist() == pytest.approx([1e-4] * 6 + [1e-3] * 6)
    assert values["swarm.sigma"].tolist() == pytest.approx([0.1, 0.1, 0.2, 0.2, 0.3, 0.3] * 2)
    assert sweep.row_seeds(cfg) == [0, 1] * 6
    assert sweep.sweep_grid(config.load([])) == [{}] and sweep.row_values(config.load([])) == {}


# a value of every sweepable key that must change a short run (from the base configs below)
CHANGED = {
    "ppo.lr": 1e-2, "ppo.gamma": 0.9, "ppo.gae_lambda": 0.5, "ppo.clip_eps": 0.01, "ppo.ent_coef": 0.5,
    "ppo.vf_coef": 2.0, "ppo.max_grad_norm": 0.01,
    "swarm.w_max": 0.95, "swarm.w_min": 0.1, "swarm.c1_max": 3.0, "swarm.c1_min": 1.0, "swarm.c2_min": 1.0,
    "swarm.c2_max": 3.0, "swarm.sigma": 0.5, "swarm.init_scale": 0.2, "swarm.v_max": 0.01,
    "swarm.stagnation_limit": 1, "swarm.elite_streak": 1,
    "ddpg.noise": 0.5, "ddpg.random_action_prob": 0.5, "ddpg.gamma": 0.5, "ddpg.tau": 0.5, "ddpg.actor_lr": 1e-2,
    "ddpg.critic_lr": 1e-2, "ddpg.warmup_steps": 400,
}
SMALL = ["env=cartpole", "total_timesteps=2048", "ppo.num_envs=4", "ppo.num_steps=64", "max_episode_steps=20",
         "swarm.interval=1", "swarm.iterations=6", "swarm.num_particles=6", "swarm.stagnation_limit=2",
         "ddpg.warmup_steps=128", "ddpg.batch_size=32"]


@pytest.mark.parametrize("algo", ["ppo", "ahpso_ppo", "ddpg"])
@pytest.mark.slow
def test_every_sweepable_key_changes_the_run(algo):
    """Rows that each change one sweepable key from the base config, vmapped as a sweep's rows are
    (the values traced, read through `sweep.view`): every row's learner after two segments (and, for
    AHPSO-PPO, its swarm after one phase) differs from the base row's. A key the algorithm reads
    from `cfg` instead of the view, or never reads, leaves its row equal to the base."""
    import dataclasses

    from jax.flatten_util import ravel_pytree
    import jax.numpy as jnp
    import numpy as np

    from ahpso_jax.algos import hybrid, registry

    cfg = config.load([f"algo={algo}", *SMALL])
    keys = config.sweepable_keys(cfg)
    assert len(keys) >= 7 and set(keys) <= set(CHANGED), set(keys) - set(CHANGED)
    rows = [{}] + [{k: CHANGED[k]} for k in keys]
    values = {k: jnp.asarray([r.get(k, OmegaConf.select(cfg, k)) for r in rows],
                             jnp.int32 if isinstance(CHANGED[k], int) else jnp.float32) for k in keys}
    # full phases: at this short time limit the stop at the task's maximum would end each phase at
    # its start evaluation, where no swarm key has acted yet
    env = dataclasses.replace(training.make_env(cfg), max_step_reward=None)
    n_iterations = training.sizes(cfg)[0]

    def run(values):
        view = sweep.view(cfg, values)
        algorithm = registry.get(algo).make(env, view, n_iterations)
        state = algorithm.init(jax.random.PRNGKey(0))
        for i in range(2):
            state, _ = algorithm.segment(state, jax.numpy.int32(i))
        out = [ravel_pytree(algorithm.params_of(state))[0]]
        if algo == "ahpso_ppo":
            init, _, phase = hybrid.make_hybrid(env, view, n_iterations)
            start = init(jax.random.PRNGKey(0))
            out.append(phase(start.ppo.params, start.critic_opt_state, jax.random.PRNGKey(1), 1e-3)
                       .swarm.positions.ravel())
        return jnp.concatenate(out)

    out = np.asarray(jax.jit(jax.vmap(run))(values))
    unchanged = [k for i, k in enumerate(keys) if np.array_equal(out[i + 1], out[0])]
    assert not unchanged, f"sweeping these changed nothing: {unchanged}"


def _rows(path):
    return list(csv.DictReader(open(path)))


def _same_rows(swept_rows, plain_rows, key):
    """The swept run's rows for one (setting, seed) against a plain run's, all but the clock."""
    assert len(swept_rows) == len(plain_rows) > 0
    for a, b in zip(swept_rows, plain_rows):
        a = {k: v for k, v in a.items() if k not in ("wall_time_s",) + key}
        b = {k: v for k, v in b.items() if k != "wall_time_s"}
        assert a == b


@pytest.mark.slow
def test_a_swept_row_is_the_plain_run_with_that_value(tmp_path, monkeypatch, capsys):
    """3 learning rates x 2 seeds in one program (traced once), against seed 1 at lr 1e-3 alone."""
    monkeypatch.chdir(tmp_path)  # the CLI's entry point in this process, as test_cli's subprocess runs it
    assert main(["algo=ppo", *TINY_PPO, "num_seeds=2", "sweep.ppo.lr=[1e-4,1e-3,3e-3]", "run_dir=swept"]) == 0
    assert "ppo.lr=0.001: final return IQM" in capsys.readouterr().out
    assert main(["algo=ppo", *TINY_PPO, "seed=1", "ppo.lr=1e-3", "run_dir=plain"]) == 0

    summary = json.loads((tmp_path / "swept" / "summary.json").read_text())
    assert summary["traces"] == 1 and len(summary["final_return"]) == 6
    assert summary["sweep"]["keys"] == ["ppo.lr"]
    settings = summary["sweep"]["settings"]
    assert [s["ppo.lr"] for s in settings] == [1e-4, 1e-3, 3e-3]
    for s in settings:
        assert len(s["final_return"]) == 2
        lo, hi = s["final_return_iqm_ci95"]
        assert lo <= s["final_return_iqm"] <= hi
    plain = json.loads((tmp_path / "plain" / "summary.json").read_text())
    assert settings[1]["final_return"][1] == plain["final_return"][0]
    assert (tmp_path / "swept" / sweep.PLOT_FILE).read_bytes()[:4] == b"\x89PNG"

    rows = _rows(tmp_path / "swept" / "metrics.csv")
    assert list(rows[0])[:3] == ["seed", "ppo.lr", "iteration"]
    assert [(r["seed"], r["ppo.lr"]) for r in rows[:6]] == [("0", "0.0001"), ("1", "0.0001"), ("0", "0.001"),
                                                            ("1", "0.001"), ("0", "0.003"), ("1", "0.003")]
    mine = [r for r in rows if r["seed"] == "1" and r["ppo.lr"] == "0.001"]
    _same_rows(mine, _rows(tmp_path / "plain" / "metrics.csv"), ("ppo.lr",))


@pytest.mark.slow
def test_a_swept_grid_point_of_the_hybrid_is_the_plain_run(tmp_path, monkeypatch):
    """A 2 x 2 grid over a float and an int swarm key, with a swarm phase per cycle."""
    tiny = [*TINY_PPO, "total_timesteps=3072", "swarm.interval=2", "swarm.iterations=3", "swarm.num_particles=4"]
    monkeypatch.chdir(tmp_path)
    assert main(["algo=ahpso_ppo", *tiny, "sweep.swarm.init_scale=[0.05,0.5]", "sweep.swarm.stagnation_limit=[1,2]",
                 "run_dir=swept"]) == 0
    assert main(["algo=ahpso_ppo", *tiny, "swarm.init_scale=0.5", "swarm.stagnation_limit=1", "run_dir=plain"]) == 0
    rows = _rows(tmp_path / "swept" / "metrics.csv")
    point = [r for r in rows if r["swarm.init_scale"] == "0.5" and r["swarm.stagnation_limit"] == "1"]
    _same_rows(point, _rows(tmp_path / "plain" / "metrics.csv"), ("swarm.init_scale", "swarm.stagnation_limit"))
    # both swept values are used: the four settings' swarm phases differ
    runs = {}
    for r in rows:
        runs.setdefault((r["swarm.init_scale"], r["swarm.stagnation_limit"]), []).append(
            (r["swarm_best_return"], r["swarm_mutations"], r["policy_loss"]))
    assert len(set(map(tuple, runs.values()))) == 4
