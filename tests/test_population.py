"""algo=pbt_ppo: the box, exploit copies bit for bit, explore stays in the box (the swarm's and PBT's), an
untouched member trains as a sweep's row would, the CLI's files, and one-line errors. (Resume after kill -9:
test_checkpoints.py.)"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ahpso_jax import config, training
from ahpso_jax.algos import population
from ahpso_jax.train import main

# 4 members, 2 PPO iterations a step, 3 steps; every searched key
TINY = ["algo=pbt_ppo", "env=cartpole", "ppo.num_envs=4", "ppo.num_steps=32", "population.size=4",
        "population.interval=2", "total_timesteps=3072", "max_episode_steps=30", "eval_episodes=2",
        "progress=false", "population.search=[lr,ent_coef,vf_coef,max_grad_norm,clip_eps,gae_lambda,gamma]"]


def tiny(*args):
    return config.load(TINY + list(args))


@pytest.mark.parametrize("key", sorted(population.BOX_SCALES))
def test_the_box_maps_its_ends_and_back(key):
    low, high = config._default_boxes()[key]
    scale = population.BOX_SCALES[key]
    u = jnp.linspace(0.0, 1.0, 11)
    x = population.from_box(u, low, high, scale)
    np.testing.assert_allclose([x[0], x[-1]], [low, high], rtol=1e-5)
    assert bool(jnp.all(jnp.diff(x) > 0))  # monotone
    np.testing.assert_allclose(population.to_box(x, low, high, scale), u, atol=1e-5)
    if scale != "linear":  # log scales: equal steps in u are equal ratios (of x, or of 1 - x)
        r = x[1:] / x[:-1] if scale == "log" else (1 - x[1:]) / (1 - x[:-1])
        np.testing.assert_allclose(r, r[0], rtol=1e-4)


def test_a_step_without_a_finished_episode_keeps_the_members_last_fitness():
    """The fitness is the mean over the iterations where episodes ended; a member with none keeps
    its previous fitness (-inf before the first step)."""
    nan = np.nan
    returns = jnp.array([[10.0, nan, 30.0], [nan, nan, nan], [nan, nan, nan], [5.0, 5.0, 5.0]])
    previous = jnp.array([1.0, 7.0, -jnp.inf, 2.0])
    np.testing.assert_array_equal(population.step_fitness(returns, previous), [20.0, 7.0, -np.inf, 5.0])


def one_step(cfg):
    tr = training.make_train(cfg)  # builds the env
    init, segment, _ = population.make_population(tr.env, cfg, tr.num_iterations)
    state = jax.jit(init)(jax.random.PRNGKey(3))
    after, metrics = jax.jit(segment)(state, jnp.int32(0))
    return state, after, metrics


# the exploit test's populations normalise observations: the statistics (held in params) are copied too
EXPLOIT = ["ppo.normalize_obs=true", "population.fraction=0.5", "population.search=[lr]"]


@pytest.mark.slow
def test_exploit_copies_the_chosen_members_params_and_adam_state_bit_for_bit():
    """`select` (copy, nothing explored) against `random` (neither) from the same state: the members
    train the same before the step, so each select member is, after it, its parent's random member
    (params with the observation statistics, Adam state) and keeps its own envs and key."""
    _, kept, m_random = one_step(tiny("population.method=random", *EXPLOIT))
    _, copied, m_select = one_step(tiny("population.method=select", *EXPLOIT))
    parent = np.array([int(m_select[f"m{j}_parent"][-1]) for j in range(4)])
    fitness = np.array([float(m_select[f"m{j}_fitness"][-1]) for j in range(4)])
    order = np.argsort(-fitness, kind="stable")
    assert set(parent[order[2:]]) <= set(order[:2]) and list(parent[order[:2]]) == list(order[:2])
    np.testing.assert_array_equal(fitness, [float(m_random[f"m{j}_fitness"][-1]) for j in range(4)])
    for part in ("params", "opt_state"):
        want = jax.tree.map(lambda x: np.asarray(x)[parent], getattr(kept.members, part))
        for a, b in zip(jax.tree.leaves(getattr(copied.members, part)), jax.tree.leaves(want)):
            np.testing.assert_array_equal(a, b)
    for a, b in zip(jax.tree.leaves((copied.members.env_state, copied.members.key, copied.u)),
                    jax.tree.leaves((kept.members.env_state, kept.members.key, kept.u))):
        np.testing.assert_array_equal(a, b)
    assert (parent != np.arange(4)).sum() >= 1


def assert_in_boxes(cfg, column):
    """Every member's every searched value (`column(name) -> [iterations]`) lies in its box, and
    the values move (most members in most keys)."""
    moved = 0
    for key in cfg.population.search:
        low, high = cfg.population.boxes[key]
        for j in range(cfg.population.size):
            v = column(f"m{j}_{key}")
            assert np.all(v >= low * (1 - 1e-5)) and np.all(v <= high * (1 + 1e-5)), (key, j, v)
            moved += len(np.unique(v)) > 1
    assert moved >= cfg.population.size * len(cfg.population.search) // 2


# large moves over three steps (pbt: x4 or /4; ahpso: a clamp of the whole box, a large mutation)
LARGE_MOVES = ["population.perturb=4.0", "population.v_max=1.0", "population.sigma=2.0", "total_timesteps=6144",
               "population.fraction=0.5"]


@pytest.mark.slow
def test_the_swarms_explore_keeps_every_hyperparameter_in_its_box():
    cfg = tiny("population.method=ahpso", *LARGE_MOVES)
    tr = training.make_train(cfg)
    _, metrics, _ = jax.jit(tr.train)(training.seed_keys(cfg))
    assert_in_boxes(cfg, lambda name: np.asarray(metrics[name])[:, 0])


@pytest.mark.slow
def test_an_unchanged_member_trains_as_a_sweep_row_with_its_values():
    """`random` (no exploit, no explore): after one step every member is bit for bit the row of the
    trainer's own PPO sweep over the members' drawn learning rates (the same iterations, so the
    same schedule), run from the members' start states."""
    from ahpso_jax import sweep

    cfg = tiny("population.method=random", "population.search=[lr]")  # (a sweep's rows sharded over two
    state, after, _ = one_step(cfg)  # devices round the observation statistics' sums otherwise: one ulp)
    lr = np.asarray(population.from_box(state.u[:, 0], *cfg.population.boxes["lr"], "log"))
    ppo_args = [a for a in TINY if not a.startswith("population.")] + ["algo=ppo", "total_timesteps=768"]
    sweep_cfg = config.load(ppo_args + [f"sweep.ppo.lr=[{','.join(map(repr, lr.tolist()))}]"])
    assert training.plan(sweep_cfg).num_iterations == training.plan(cfg).num_iterations
    tr = training.make_train(sweep_cfg)
    values = {"ppo.lr": jnp.asarray(sweep.row_values(sweep_cfg)["ppo.lr"])}
    np.testing.assert_array_equal(values["ppo.lr"], lr)
    carry, run = training.Carry(state.members, jnp.zeros(4), values), jax.jit(tr.run_chunk)
    for i in range(cfg.population.interval):
        carry, _ = run(carry, i, 1)
    for a, b in zip(jax.tree.leaves(carry.state.params), jax.tree.leaves(after.members.params)):
        np.testing.assert_array_equal(a, b)


@pytest.mark.slow
def test_the_cli_writes_the_population_and_its_plot_and_pbts_explore_stays_in_the_box(tmp_path):
    """PBT's rule through the CLI: metrics.csv has each member's values (in their boxes), fitness
    and parent, the run saves the best member's actor, and population.png is written."""
    import csv

    import ahpso_jax

    run = tmp_path / "run"
    args = TINY + ["population.method=pbt", *LARGE_MOVES]
    assert main(args + [f"run_dir={run}", "checkpoint_every=0"]) == 0
    rows = list(csv.DictReader(open(run / "metrics.csv")))
    assert len(rows) == 12 and {"m3_lr", "m3_fitness", "m3_parent", "best_member", "return_population"} <= set(rows[0])
    assert_in_boxes(tiny(*args[len(TINY):]), lambda name: np.array([float(r[name]) for r in rows]))
    parents = [(j, int(r[f"m{j}_parent"])) for r in rows for j in range(4) if r[f"m{j}_parent"] != "-1"]
    assert len(parents) == 6 * 4 and any(j != p for j, p in parents)  # each member once a step; some copied
    assert (run / "population.png").stat().st_size > 10_000
    policy = ahpso_jax.load_policy(run)
    assert policy(np.zeros(4, np.float32)) in (0, 1)


@pytest.mark.parametrize("args, message", [
    (["population.search=[lr,num_envs]"], "population.search: 'num_envs' cannot be searched; valid: lr,"),
    (["population.search=[]"], "population.search=[] must name at least one key"),
    (["population.boxes.lr=[1e-3,1e-3]"], "population.boxes.lr=[0.001, 0.001] must be [low, high] with low < high"),
    (["population.boxes.lr=[0,1e-3]"], "population.boxes.lr=[0.0, 0.001] must be > 0 (a log box)"),
    (["population.size=2"], "population.size=2 must be >= 3 (AHPSO has three groups"),
    (["population.method=pbt", "population.size=1"], "population.size=1 must be >= 2"),
    (["population.method=grid"], "population.method='grid' is not a method; valid: ahpso, pbt, select, random"),
    (["population.size=5", "population.fraction=0.5"], "ceil(fraction * size) = 3 copiers"),
    (["total_timesteps=512"], "total_timesteps=512 must be >= population.size * ppo.num_envs"),
    (["sweep.ppo.lr=[1e-4,1e-3]"], "sweep.ppo.lr: ppo.lr is searched by the population"),
])
def test_bad_population_settings_exit_2_with_one_line(args, message, capsys, tmp_path):
    assert main(TINY + list(args) + [f"run_dir={tmp_path / 'never'}"]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1, err
