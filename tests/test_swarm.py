"""AHPSO and plain PSO: the equations, the invariants, and convergence."""

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from ahpso_jax import swarm
from ahpso_jax.swarm import ahpso, pso
from ahpso_jax.swarm.state import tell

BOUNDED = dict(x_min=-5.0, x_max=5.0, v_max=1.0, init_scale=2.0)


def rastrigin(x):
    return 10.0 * x.size + jnp.sum(x**2 - 10.0 * jnp.cos(2 * jnp.pi * x))


def sphere(x):
    return jnp.sum(x**2)


def test_schedules_hit_their_end_points():
    cfg = ahpso.AHPSOConfig(iterations=20)
    assert ahpso.schedules(0, cfg) == pytest.approx((0.9, 2.5, 0.5))
    assert ahpso.schedules(20, cfg) == pytest.approx((0.4, 0.5, 2.5))
    assert ahpso.schedules(10, cfg) == pytest.approx((0.65, 1.5, 1.5))


@pytest.mark.parametrize("p, sizes", [(5, (1, 3, 1)), (20, (4, 12, 4)), (21, (4, 13, 4)), (100, (20, 60, 20))])
def test_group_sizes(p, sizes):
    assert ahpso.group_sizes(p) == sizes


def test_every_group_has_a_particle_for_any_size():
    for p in range(3, 201):
        g, c, b = ahpso.group_sizes(p)
        assert min(g, c, b) >= 1 and g + c + b == p
    with pytest.raises(ValueError, match="num_particles"):
        ahpso.AHPSOConfig(num_particles=2)


def test_rank_weights_eq_11_12():
    w = np.exp(-np.arange(4) / 8.0)
    np.testing.assert_allclose(ahpso.rank_weights(4), w / w.sum(), rtol=1e-6)


@pytest.mark.parametrize("cfg", [ahpso.AHPSOConfig(iterations=60, **BOUNDED), pso.PSOConfig(iterations=60, **BOUNDED)])
@pytest.mark.slow
def test_pbest_never_worse_and_gbest_is_best_pbest(cfg):
    algo = ahpso if isinstance(cfg, ahpso.AHPSOConfig) else pso
    state = algo.init(jax.random.PRNGKey(0), jnp.full((6,), 3.0), cfg)
    fit = jax.jit(jax.vmap(rastrigin))
    step = jax.jit(functools.partial(algo.step, cfg=cfg))
    previous_pbest, previous_gbest = np.full(cfg.num_particles, np.inf), np.inf
    for t in range(cfg.iterations):
        f = fit(state.positions)
        told = tell(state, f)
        pb = np.asarray(told.pbest_fitness)
        assert (pb <= previous_pbest).all()
        assert float(told.gbest_fitness) == pb.min() <= previous_gbest
        np.testing.assert_allclose(fit(told.pbest), pb, rtol=1e-5)  # pbest fitness is the fitness of pbest
        np.testing.assert_allclose(rastrigin(told.gbest), told.gbest_fitness, rtol=1e-5)
        previous_pbest, previous_gbest = pb, float(told.gbest_fitness)
        state = step(jax.random.PRNGKey(t + 1), state, f)
    _, _, history = swarm.minimize(rastrigin, jnp.full((6,), 3.0), jax.random.PRNGKey(0), cfg)
    assert (np.diff(np.asarray(history["gbest_fitness"])) <= 0).all()


def test_mutation_fires_exactly_when_stagnation_reaches_k():
    cfg = ahpso.AHPSOConfig(iterations=20, stagnation_limit=4)
    _, _, history = swarm.minimize(lambda x: jnp.float32(1.0), jnp.zeros(3), jax.random.PRNGKey(0), cfg)
    # tell 0 (the start) improves (inf -> 1): stagnation 0; then 1, 2, 3, 4 -> the next move mutates and
    # restarts; 1, 2, 3, 4 -> mutate ... Row k says whether evaluation k's positions came from a mutating
    # move: evaluations 5, 9, 13, 17. After the last tell (row 20, stagnation 4) no move follows, so no
    # mutation is counted that was never evaluated.
    np.testing.assert_array_equal(history["stagnation"][:7], [0, 1, 2, 3, 4, 1, 2])
    expected = np.zeros(21, bool)
    expected[[5, 9, 13, 17]] = True
    np.testing.assert_array_equal(history["mutated"], expected)
    assert int(history["stagnation"][-1]) == 4


@pytest.mark.parametrize("make", [ahpso.AHPSOConfig, pso.PSOConfig])
@pytest.mark.slow
def test_every_move_is_evaluated_the_last_one_included(make):
    """Algorithm 1's order: the start is evaluated, then each of the T moves, so the last move (w_min,
    c1_min, c2_max for AHPSO) is told too: T + 1 evaluations, and the final positions' fitness is known."""
    cfg = make(num_particles=6, iterations=7, **BOUNDED)
    seen = []

    def evaluate(_, positions):
        jax.debug.callback(lambda x: seen.append(np.asarray(x)), positions)
        return jax.vmap(sphere)(positions)

    final, history = swarm.run_population(evaluate, jnp.full((4,), 2.0), jax.random.PRNGKey(0), cfg)
    jax.effects_barrier()
    assert len(seen) == cfg.iterations + 1 and history["gbest_fitness"].shape == (cfg.iterations + 1,)
    assert int(final.iteration) == cfg.iterations + 1
    np.testing.assert_array_equal(seen[-1], final.positions)  # the last move's positions were evaluated
    np.testing.assert_allclose(final.fitness, jax.vmap(sphere)(final.positions), rtol=1e-6)
    best = min(float(jax.vmap(sphere)(jnp.asarray(x)).min()) for x in seen)
    np.testing.assert_allclose(float(final.gbest_fitness), best, rtol=1e-6)


@pytest.mark.slow
def test_mutation_adds_sigma_cauchy_to_positions():
    """The same draws with and without the mutation differ by exactly sigma * Cauchy noise, and the noise is Cauchy."""
    cfg = ahpso.AHPSOConfig(num_particles=5, stagnation_limit=1, sigma=0.1)
    state = ahpso.init(jax.random.PRNGKey(0), jnp.zeros(2), cfg)
    state = tell(tell(state, jnp.arange(5.0)), jnp.arange(5.0))  # second tell: no improvement -> stagnation 1
    d = ahpso.draw(jax.random.PRNGKey(1), state, cfg)
    moved = ahpso.move_with(state, d, cfg)
    calm = ahpso.move_with(state.replace(stagnation=jnp.int32(0)), d, cfg)  # same draws, below K
    np.testing.assert_allclose(moved.positions - calm.positions, 0.1 * d.cauchy, rtol=1e-5, atol=1e-7)
    np.testing.assert_array_equal(moved.velocities, calm.velocities)  # the jump is not a velocity
    assert bool(moved.mutated) and int(moved.stagnation) == 0 and not bool(calm.mutated)
    # under a speed limit the jump is clipped like a velocity: no coordinate moves more than v_max
    limited = dataclasses.replace(cfg, v_max=0.05)
    jumped = ahpso.move_with(state, d, limited)
    still = ahpso.move_with(state.replace(stagnation=jnp.int32(0)), d, limited)
    np.testing.assert_allclose(jumped.positions - still.positions, np.clip(0.1 * d.cauchy, -0.05, 0.05),
                               rtol=1e-5, atol=1e-7)
    assert (np.abs(0.1 * np.asarray(d.cauchy)) > 0.05).any()  # the limit bound some coordinate here
    # standard Cauchy: median |X| = 1, P(|X| > 10) = 1 - 2 atan(10) / pi = 0.0635
    big = ahpso.init(jax.random.PRNGKey(0), jnp.zeros(500), ahpso.AHPSOConfig(num_particles=20, stagnation_limit=1))
    big = tell(tell(big, jnp.arange(20.0)), jnp.arange(20.0))
    noise = np.abs(np.asarray(ahpso.draw(jax.random.PRNGKey(2), big, ahpso.AHPSOConfig(num_particles=20,
                                                                                        stagnation_limit=1)).cauchy))
    assert abs(np.median(noise) - 1.0) < 0.03 and abs((noise > 10).mean() - 0.0635) < 0.006


def test_particle_0_is_x0_and_the_others_spread_by_init_scale():
    x0 = jnp.linspace(-1.0, 1.0, 50)
    state = ahpso.init(jax.random.PRNGKey(3), x0, ahpso.AHPSOConfig(num_particles=20, init_scale=0.3))
    np.testing.assert_array_equal(state.positions[0], x0)
    np.testing.assert_allclose(np.std(np.asarray(state.positions[1:] - x0)), 0.3, rtol=0.1)
    assert (np.asarray(state.velocities) == 0).all()


@pytest.mark.slow
def test_draw_picks_a_peer_other_than_self_and_partners_from_the_right_groups():
    cfg = ahpso.AHPSOConfig(num_particles=20)
    n_gp = ahpso.group_sizes(20)[0]
    state = ahpso.init(jax.random.PRNGKey(0), jnp.zeros(3), cfg)
    fitness = jax.random.permutation(jax.random.PRNGKey(1), 20).astype(jnp.float32)
    state = tell(state, fitness)
    elite = np.zeros(20, np.int32)
    elite[[3, 11]] = 2  # two elite particles
    state = state.replace(improve_streak=jnp.asarray(elite))
    _, rank0 = ahpso.sort_order(state.fitness)
    rank0 = np.asarray(rank0)
    draws = jax.vmap(lambda k: ahpso.draw(k, state, cfg))(jax.random.split(jax.random.PRNGKey(2), 500))
    gp = rank0 < n_gp
    peers = np.asarray(draws.gp_peer)[:, gp]
    assert (peers != rank0[gp]).all() and (peers >= 0).all() and (peers < n_gp).all()
    assert set(np.unique(peers[:, 0])) == set(range(n_gp)) - {rank0[gp][0]}  # every other slot gets drawn
    for name in ("cp_gp", "bp_gp"):
        slots = np.asarray(getattr(draws, name))
        assert (slots >= 0).all() and (slots < n_gp).all() and len(np.unique(slots)) == n_gp, name
    assert set(np.unique(np.asarray(draws.cp_ep))) == {3, 11}  # EP partners are elite particles only
    assert 0.45 < np.asarray(draws.cross).mean() < 0.55  # eq 19's fair coin


def test_bounds_put_a_leaving_coordinate_on_the_wall_with_reversed_half_velocity():
    from ahpso_jax.swarm.state import clip_motion

    x = jnp.array([[0.0, 4.0, -4.5]])
    v = jnp.array([[1.0, 2.0, -3.0]])
    new_x, new_v = clip_motion(x, v, v_max=2.5, x_min=-5.0, x_max=5.0)
    np.testing.assert_allclose(new_x, [[1.0, 5.0, -5.0]])  # inside; over the top wall; v clamped to -2.5, then wall
    np.testing.assert_allclose(new_v, [[1.0, -1.0, 1.25]])
    free_x, free_v = clip_motion(x, v, v_max=np.inf, x_min=-np.inf, x_max=np.inf)
    np.testing.assert_array_equal(free_x, x + v)  # unbounded: eq 7 exactly
    np.testing.assert_array_equal(free_v, v)


@pytest.mark.parametrize("make", [pso.PSOConfig, ahpso.AHPSOConfig])
def test_a_stopped_run_is_the_full_run_cut_short(make):
    """`run`'s stop rule (the hybrid's phase uses it): the evaluations before it holds are the full
    run's bit for bit; after it, nothing moves and nothing is evaluated (the evaluation's own info
    rows are zeros) and the state is the one the rule stopped."""
    cfg = make(num_particles=6, iterations=8, **BOUNDED)

    def evaluate(_, positions):
        return jax.vmap(rastrigin)(positions), {"evaluated": jnp.int32(1)}

    go = jax.jit(lambda stop: swarm.run_population(evaluate, jnp.full((4,), 2.0), jax.random.PRNGKey(0), cfg, stop),
                 static_argnums=0)
    full_state, full = go(None)
    stopped_state, stopped = go(lambda st: st.iteration >= 4)  # after the start and 3 moves
    for name in swarm.state.HISTORY:
        np.testing.assert_array_equal(stopped[name][:4], full[name][:4], err_msg=name)
        np.testing.assert_array_equal(stopped[name][4:], np.repeat(stopped[name][3:4], 5, axis=0), err_msg=name)
    np.testing.assert_array_equal(full["evaluated"], np.ones(9))
    np.testing.assert_array_equal(stopped["evaluated"], [1, 1, 1, 1, 0, 0, 0, 0, 0])
    assert int(stopped_state.iteration) == 4 and int(full_state.iteration) == 9
    assert float(stopped_state.gbest_fitness) == float(full["gbest_fitness"][3])
    assert not np.array_equal(stopped_state.positions, full_state.positions)


def test_since_improved_counts_tells_without_a_gbest_improvement_through_the_mutation():
    """`since_improved` (the hybrid's `swarm.patience`) counts as the stagnation counter does, but the
    mutation does not reset it."""
    cfg = ahpso.AHPSOConfig(iterations=12, stagnation_limit=3)
    final, history = swarm.run_population(lambda _, x: jnp.ones(x.shape[0]), jnp.zeros(3), jax.random.PRNGKey(0), cfg)
    assert history["mutated"].any()  # the mutation fired and reset `stagnation`
    assert int(final.since_improved) == 12 > int(final.stagnation)


@pytest.mark.parametrize("make", [pso.PSOConfig, ahpso.AHPSOConfig])
def test_walls_do_not_trap_particles(make):
    """Shifted 30-D sphere in [-100, 100]: a particle on a wall comes back. With the old clamp
    (position clipped, velocity kept) plain PSO's median was 1e4, a coordinate stuck at +-100."""
    cfg = make(num_particles=20, iterations=1000, x_min=-100.0, x_max=100.0, v_max=40.0)
    algo = ahpso if make is ahpso.AHPSOConfig else pso
    shift = jax.random.uniform(jax.random.PRNGKey(0), (30,), minval=-2.0, maxval=2.0)
    start = jax.random.uniform(jax.random.PRNGKey(1), (20, 30), minval=-100.0, maxval=100.0)
    state = algo.init(jax.random.PRNGKey(2), jnp.zeros(30), cfg).replace(positions=start, pbest=start)
    fitness = jax.vmap(lambda x: sphere(x - shift))
    final, _ = jax.jit(lambda s: swarm.run(lambda _, x: fitness(x), lambda _: s, lambda k, st: algo.move(k, st, cfg),
                                           jax.random.PRNGKey(3), cfg.iterations))(state)
    assert (np.abs(np.asarray(final.positions)) <= 100.0).all()
    on_wall = np.isclose(np.abs(np.asarray(final.positions)), 100.0).mean()
    assert on_wall < 0.05, on_wall
    assert float(final.gbest_fitness) < (1e-3 if make is pso.PSOConfig else 5e3)  # the start: ~6.7e4


@pytest.mark.slow
def test_ahpso_as_written_diverges_unbounded_and_toward_better_does_not():
    """docs/ahpso.md, "Divergence": eq 15 pushes the better GP particle away from its peer with no
    random factor, and Table 1's first w, c1, c2 are outside PSO's stability region, so an
    unbounded swarm flies apart (30-D Rastrigin from x0 = 3). `eq15_toward_better` keeps it bounded."""
    from ahpso_jax.kernels.trig import cos_2pi

    rastrigin_poly = lambda x: 10.0 * x.size + jnp.sum(x**2 - 10.0 * cos_2pi(x))
    x0 = jnp.full((30,), 3.0)

    def spread(cfg):
        final, _ = jax.jit(lambda k: swarm.run_population(lambda _, x: jax.vmap(rastrigin_poly)(x), x0, k, cfg))(
            jax.random.PRNGKey(0))
        return float(np.median(np.linalg.norm(np.asarray(final.positions) - np.asarray(x0), axis=1)))

    assert spread(ahpso.AHPSOConfig(iterations=300, init_scale=1.0)) > 1e6
    assert spread(ahpso.AHPSOConfig(iterations=1000, init_scale=1.0, eq15_toward_better=True)) < 1e3
    assert spread(pso.PSOConfig(iterations=300, init_scale=1.0)) < 50


@pytest.mark.parametrize("cfg", [ahpso.AHPSOConfig(iterations=30, **BOUNDED), pso.PSOConfig(iterations=30, **BOUNDED)])
@pytest.mark.slow
def test_vmapped_swarms_equal_swarms_run_one_by_one(cfg):
    x0 = {"w": jnp.full((3, 2), 2.5), "b": jnp.full((2,), 0.5)}
    fitness = lambda p: rastrigin(p["w"]) + sphere(p["b"])
    keys = jax.random.split(jax.random.PRNGKey(7), 3)
    minimize = jax.jit(swarm.minimize, static_argnums=(0, 3))
    batched = jax.vmap(lambda k: minimize(fitness, x0, k, cfg))(keys)
    for i, key in enumerate(keys):
        best, best_f, hist = minimize(fitness, x0, key, cfg)
        assert best["w"].shape == (3, 2)  # pytree in, pytree out
        np.testing.assert_allclose(best_f, batched[1][i], rtol=1e-5)
        np.testing.assert_allclose(best["w"], batched[0]["w"][i], rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(hist["gbest_fitness"], batched[2]["gbest_fitness"][i], rtol=1e-5)
        again = minimize(fitness, x0, key, cfg)  # same key, same result
        np.testing.assert_array_equal(best["w"], again[0]["w"])
    assert not np.allclose(batched[2]["gbest_fitness"][0], batched[2]["gbest_fitness"][1])


def test_each_group_moves_as_the_equations_say():
    """One AHPSO move on f(x) = |x|^2 in 2-D, 10 particles (GP 2, CP 6, BP 2), fixed draws."""
    cfg = ahpso.AHPSOConfig(num_particles=10, iterations=10)
    P, D = 10, 2
    rng = np.random.default_rng(0)
    x = rng.normal(size=(P, D)).astype(np.float32)
    v = rng.normal(size=(P, D)).astype(np.float32) * 0.1
    p = (x + rng.normal(size=(P, D)) * 0.1).astype(np.float32)
    f = (x**2).sum(1)
    order = np.argsort(f)
    streak = np.zeros(P, np.int32)
    streak[order[5]] = 2  # the one elite particle (a CP member)
    state = ahpso.init(jax.random.PRNGKey(0), jnp.zeros(D), cfg).replace(
        positions=jnp.asarray(x), velocities=jnp.asarray(v), pbest=jnp.asarray(p), fitness=jnp.asarray(f),
        pbest_fitness=jnp.asarray((p**2).sum(1)), gbest=jnp.asarray(p[np.argmin((p**2).sum(1))]),
        improve_streak=jnp.asarray(streak), iteration=jnp.int32(3))
    g = p[np.argmin((p**2).sum(1))]
    d = ahpso.Draws(
        r1=jnp.asarray(rng.random((P, D)), jnp.float32), r2=jnp.asarray(rng.random((P, D)), jnp.float32),
        gp_peer=jnp.asarray(np.where(np.argsort(order) == 0, 1, 0), jnp.int32),  # the two GP particles pair up
        cp_gp=jnp.asarray(rng.integers(0, 2, P), jnp.int32), cp_ep=jnp.full((P,), order[5], jnp.int32),
        cross=jnp.asarray(rng.random((P, D)) > 0.5), bp_gp=jnp.asarray(rng.integers(0, 2, P), jnp.int32),
        cauchy=jnp.zeros((P, D)))
    got = np.asarray(ahpso.velocities(state, d, cfg))
    w, c1, c2 = 0.9 - 0.5 * 0.3, 2.5 - 2.0 * 0.3, 0.5 + 2.0 * 0.3
    r1, r2 = np.asarray(d.r1), np.asarray(d.r2)
    best, second = order[0], order[1]
    # GP: the best particle beats its peer -> eq 15; the second does not -> eq 6
    np.testing.assert_allclose(got[best], w * v[best] + c2 * (x[best] - x[second]), rtol=1e-5)
    np.testing.assert_allclose(got[second], w * v[second] + c1 * r1[second] * (p[second] - x[second])
                               + c2 * r2[second] * (g - x[second]), rtol=1e-5)
    # CP: eq 17 with the crossover particle of eq 19 (elite = order[5])
    for i in order[2:8]:
        gp_partner = x[order[int(d.cp_gp[i])]]
        m = np.where(np.asarray(d.cross[i]), x[order[5]], gp_partner)
        want = w * v[i] + c1 * r1[i] * (p[i] - x[i]) + c2 * r2[i] * (m - x[i])
        np.testing.assert_allclose(got[i], want, rtol=1e-5)
    # BP: eq 13 towards the drawn GP particle
    for i in order[8:]:
        np.testing.assert_allclose(got[i], w * v[i] + c2 * (x[order[int(d.bp_gp[i])]] - x[i]), rtol=1e-5)
    # with no elite particle, m is the GP partner
    state_no_ep = state.replace(improve_streak=jnp.zeros(P, jnp.int32))
    got = np.asarray(ahpso.velocities(state_no_ep, d, cfg))
    i = order[3]
    gp_partner = x[order[int(d.cp_gp[i])]]
    np.testing.assert_allclose(got[i], w * v[i] + c1 * r1[i] * (p[i] - x[i]) + c2 * r2[i] * (gp_partner - x[i]),
                               rtol=1e-5)


def test_bp_draws_follow_the_rank_weights():
    cfg = ahpso.AHPSOConfig(num_particles=20)
    state = ahpso.init(jax.random.PRNGKey(0), jnp.zeros(2), cfg)
    state = tell(state, jnp.arange(20.0))
    draws = jax.vmap(lambda k: ahpso.draw(k, state, cfg).bp_gp)(jax.random.split(jax.random.PRNGKey(1), 4000))
    freq = np.bincount(np.asarray(draws).ravel(), minlength=4) / draws.size
    np.testing.assert_allclose(freq, ahpso.rank_weights(4), atol=0.01)


@pytest.mark.slow
def test_pso_refines_the_10d_sphere_and_ahpso_as_written_stalls_where_stated():
    """From f = 40 (x0 = 2 in every dimension), bounded. Plain PSO refines to ~0. AHPSO, as the
    paper writes it, keeps a spread around its best particles (eq 15 pushes the best away from
    its peer; eq 13 with c2 > 2 overshoots) and stalls near 0.1: docs/ahpso.md states this, so
    the test pins it between bounds that a change in either direction would cross."""
    minimize = jax.jit(swarm.minimize, static_argnums=(0, 3))
    _, best_pso, _ = minimize(sphere, jnp.full((10,), 2.0), jax.random.PRNGKey(0), pso.PSOConfig(iterations=300,
                                                                                                 **BOUNDED))
    assert float(best_pso) < 1e-3
    finals = [float(minimize(sphere, jnp.full((10,), 2.0), jax.random.PRNGKey(k),
                             ahpso.AHPSOConfig(iterations=300, **BOUNDED))[1]) for k in range(5)]
    assert 1e-3 < np.median(finals) < 0.5, finals


def test_pso_move_is_eq_6_with_clercs_constants_and_the_confinement_by_hand():
    """Plain PSO's move written out in numpy: eq 6 with Clerc-Kennedy's w = 0.7298, c1 = c2 = 1.49618,
    r1 and r2 per particle and dimension (the move's own Philox draws), the velocity clamp of eq 7,
    and SPSO 2011's confinement (a coordinate past a wall is put on it, its velocity -0.5 v)."""
    from ahpso_jax.kernels import philox

    cfg = pso.PSOConfig(num_particles=6, v_max=0.3, x_min=-1.0, x_max=1.0)
    assert (cfg.w, cfg.c1, cfg.c2) == (0.7298, 1.49618, 1.49618)
    rng = np.random.default_rng(3)
    x = rng.uniform(-1, 1, (6, 3)).astype(np.float32)
    v = rng.normal(0, 1.0, (6, 3)).astype(np.float32)
    p = np.clip(x + rng.normal(0, 0.5, (6, 3)), -1, 1).astype(np.float32)
    x[0, 0], v[0, 0], p[0, 0], p[2, 0] = 0.95, 2.0, 1.0, 1.0  # particle 0 flies at the upper wall
    g = p[2]
    state = pso.init(jax.random.PRNGKey(0), jnp.zeros(3), cfg).replace(
        positions=jnp.asarray(x), velocities=jnp.asarray(v), pbest=jnp.asarray(p), gbest=jnp.asarray(g))
    key = jax.random.PRNGKey(9)
    r1, r2 = (np.asarray(philox.to_unit(w)) for w in philox.bits(key, x.shape, stream=0))
    v_new = np.clip(0.7298 * v + 1.49618 * r1 * (p - x) + 1.49618 * r2 * (g[None] - x), -0.3, 0.3)
    x_new = x + v_new
    outside = (x_new < -1) | (x_new > 1)
    assert outside.any() and (np.abs(v_new) == np.float32(0.3)).any()  # both the clamp and the walls are exercised
    moved = pso.move(key, state, cfg)
    np.testing.assert_allclose(moved.positions, np.clip(x_new, -1, 1), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(moved.velocities, np.where(outside, -0.5 * v_new, v_new), rtol=1e-5, atol=1e-6)
