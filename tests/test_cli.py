"""The command line end to end: files of a run, load_policy, and bad input."""

import csv
import json

import numpy as np
import pytest

import ahpso_jax

TINY = ["algo=ppo", "env=cartpole", "total_timesteps=2048", "ppo.num_envs=16", "ppo.num_steps=32", "eval_episodes=2",
        "num_seeds=2"]


@pytest.mark.slow
def test_tiny_run_writes_every_file(cli, tmp_path, capsys):
    result = cli(*TINY, "run_dir=out")
    assert result.returncode == 0, result.stderr
    run = tmp_path / "out"
    assert sorted(p.name for p in run.iterdir()) == [
        "config.yaml", "learning_curve.png", "metrics.csv", "params.msgpack", "summary.json"]
    summary = json.loads((run / "summary.json").read_text())
    for key in ("env", "algo", "num_seeds", "final_return", "env_steps_total", "compile_time_s", "train_time_s"):
        assert key in summary, key
    assert summary["env"] == "cartpole" and summary["algo"] == "ppo" and summary["num_seeds"] == 2
    assert len(summary["final_return"]) == 2
    assert summary["env_steps_total"] == 2 * 2048
    assert summary["traces"] == 1
    rows = list(csv.DictReader(open(run / "metrics.csv")))
    assert len(rows) == 2 * 4  # seeds x iterations
    for col in ("seed", "iteration", "env_steps", "wall_time_s", "return_mean", "policy_loss", "value_loss",
                "entropy", "approx_kl", "clip_frac"):
        assert col in rows[0], col
    assert [r["seed"] for r in rows] == ["0", "1"] * 4  # iteration by iteration: the file grows as it trains
    assert [int(r["env_steps"]) for r in rows[::2]] == [512, 1024, 1536, 2048]
    times = [float(r["wall_time_s"]) for r in rows[::2]]
    assert times == sorted(times) and times[-1] > 0
    assert (run / "learning_curve.png").read_bytes()[:4] == b"\x89PNG"
    assert "train:" in result.stderr  # the progress bar
    assert "warning:" not in result.stderr  # a run that learns is not called diverging
    assert not list(tmp_path.glob(".*incomplete*")) and not (run / "INCOMPLETE").exists()

    policy = ahpso_jax.load_policy(run)
    action = policy(np.zeros(4))
    assert isinstance(action, int) and action in (0, 1)
    assert policy(np.zeros((5, 4))).shape == (5,)
    with pytest.raises(ValueError, match="seed_index"):
        ahpso_jax.load_policy(run, seed_index=2)

    returns = ahpso_jax.evaluate_run(run, episodes=3)  # [seeds, episodes], deterministic
    assert returns.shape == (2, 3) and (returns >= 1).all()
    np.testing.assert_array_equal(returns, ahpso_jax.evaluate_run(run, episodes=3, pole_mass_scale=1.0))
    assert not np.array_equal(returns, ahpso_jax.evaluate_run(run, episodes=3, pole_length_scale=0.5))
    with pytest.raises(ValueError, match="obs_noise=-1"):
        ahpso_jax.evaluate_run(run, obs_noise=-1)

    import subprocess
    import sys

    from PIL import Image

    result = subprocess.run([sys.executable, "-m", "ahpso_jax.evaluate", "run_dir=out", "episodes=3", "render=ep.gif"],
                            cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    lines = result.stdout.splitlines()
    assert lines[0] == "ppo on cartpole (the task as trained), 3 deterministic episodes per seed:"
    assert lines[1] == f"  seed 0: {returns[0].mean():.1f} +- {returns[0].std():.1f}"  # evaluate_run's numbers
    assert lines[-1].startswith("rendered seed 0's episode")
    assert Image.open(tmp_path / "ep.gif").n_frames > 1
    from ahpso_jax import evaluate  # a bad key: the entry point's exit status and one line (in this process)

    capsys.readouterr()
    assert evaluate.main([f"run_dir={tmp_path / 'out'}", "episode=3"]) == 2
    assert capsys.readouterr().err.startswith("error: unknown key 'episode'; valid: run_dir, episodes")


@pytest.mark.parametrize("args, message", [
    (["learning_rate=0.1"], "unknown key 'learning_rate'; valid: algo,"),
    (["ppo.learning_rate=0.1"], "unknown key 'ppo.learning_rate' under 'ppo'; valid: anneal_lr,"),
    (["env=pendulum"], "env='pendulum' is not an environment; valid: cartpole, cartpole_mjx, inverted_pendulum"),
    (["algo=sac"], "algo='sac' is not an algorithm; valid: ahpso_ppo, ppo, ddpg"),
    (["swarm.num_particles=2"], "swarm.num_particles=2 must be >= 3"),
    (["swarm.iterations=-1"], "swarm.iterations=-1 must be >= 0"),
    (["swarm.method=de"], "swarm.method='de' is not a swarm; valid: ahpso, pso"),
    (["seed=abc"], "seed: Value 'abc' of type 'str' could not be converted to Integer"),
    (["total_timesteps=0"], "total_timesteps=0 must be >="),
    (["total_timesteps=-100"], "total_timesteps=-100 must be >="),
    (["num_seeds=0"], "num_seeds=0 must be >= 1"),
    (["ppo.lr=-1"], "ppo.lr=-1.0 must be > 0"),
    (["ppo"], "bad argument 'ppo': overrides are key=value"),
    (["preset=nope"], "preset='nope' is not a preset; valid: purejaxrl_cartpole"),
    # relations between keys
    (["algo=ddpg", "env=inverted_pendulum", "ddpg.batch_size=1000000"],
     "ddpg.batch_size=1000000 must be <= ddpg.buffer_size=100000"),
    (["algo=ddpg", "ddpg.buffer_size=8", "ddpg.batch_size=8"], "ddpg.buffer_size=8 must be >= ddpg.num_envs=16"),
    (["algo=ddpg", "total_timesteps=4096", "ddpg.warmup_steps=4096"],
     "ddpg.warmup_steps=4096 must be < total_timesteps=4096"),
    (["swarm.w_min=0.95"], "swarm.w_min=0.95 must be <= swarm.w_max=0.9"),
    (["ddpg.gamma=1.5"], "ddpg.gamma=1.5 must be in (0, 1]"),
    (["ddpg.noise=-0.1"], "ddpg.noise=-0.1 must be >= 0"),
    (["ddpg.actor_hidden=[]"], "ddpg.actor_hidden=[] must have at least one hidden layer"),
    (["ddpg.critic_hidden=[0]"], "ddpg.critic_hidden=[0] must be positive widths"),
    (["swarm.start=near"], "swarm.start='near' is not a choice; valid: actor, fresh"),
    (["swarm.start_gain=0"], "swarm.start_gain=0.0 must be > 0"),
    (["swarm.max_phases=0"], "swarm.max_phases=0 must be >= 1"),
    (["swarm.actor_hold=-1"], "swarm.actor_hold=-1 must be >= 0"),
    (["swarm.stuck_after=0"], "swarm.stuck_after=0 must be >= 1"),
    (["swarm.scale=per_layer"], "swarm.scale='per_layer' is not a choice; valid: absolute, layer"),
    (["swarm.scale=layer", "swarm.x_max=1"], "swarm.scale=layer needs unbounded positions"),
    (["swarm.stuck_after=5", "swarm.stuck_margin=-1"], "swarm.stuck_margin=-1.0 must be >= 0"),
    (["swarm.stuck_margin=1"], "swarm.stuck_margin=1.0 needs swarm.stuck_after"),
    (["swarm.actor_hold=3", "swarm.reuse=ppo_batch"], "swarm.actor_hold=3 needs swarm.reuse=none"),
    (["ppo.normalize_obs_preserve=true"], "ppo.normalize_obs_preserve=true needs ppo.normalize_obs=true"),
    (["env_kwargs.size=20"], "env_kwargs={'size': 20}: only gymnax/<id> envs take keyword arguments; env='cartpole'"),
    (["env=gymnax/DeepSea-bsuite", "env_kwargs.sise=20"],
     "env_kwargs={'sise': 20}: gymnax.make('DeepSea-bsuite', ...) refused them (DeepSea.__init__() got an "
     "unexpected keyword argument 'sise'); its keywords: size, action_mapping_key"),
    (["swarm.progress_weight=-1"], "swarm.progress_weight=-1.0 must be >= 0 (0: off)"),
    (["swarm.progress_weight=1"], "swarm.progress_weight=1.0 needs an env with a known axis of progress (Env.progress); "
     "env='cartpole' has none; valid: gymnax/MountainCar-v0, gymnax/MountainCarContinuous-v0, gymnax/DeepSea-bsuite"),
    (["swarm.adopt_gain=0"], "swarm.adopt_gain=0.0 must be > 0 (1: off)"),
    (["env=gymnax/MountainCarContinuous-v0", "swarm.adopt_gain=30"],
     "swarm.adopt_gain=30.0 needs discrete actions (it scales logits); env='gymnax/MountainCarContinuous-v0' is continuous"),
    (["env_kwargs.a.b=1"], "bad key 'env_kwargs.a.b': the env's keyword arguments are env_kwargs.<name>=<value>"),
])
def test_bad_input_exits_2_with_one_line(tmp_path, monkeypatch, capsys, args, message):
    """In-process (`train.main`, which the process's exit status is: `sys.exit(main())`), refused
    before anything starts: the CPU is never set up and no directory is made. The subprocess test
    below checks the status and the stderr a shell sees."""
    from ahpso_jax import train

    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(train.host_devices, "split_cpu", lambda *a: pytest.fail("bad input reached the CPU set-up"))
    assert train.main([*args, "run_dir=bad"]) == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), captured.err
    assert message in lines[0] and captured.out == ""
    assert not list(tmp_path.iterdir())


def test_bad_input_in_a_shell_exits_2_with_one_line_and_no_traceback(cli, tmp_path):
    result = cli("ddpg.gamma=1.5", "run_dir=bad")
    assert result.returncode == 2
    assert result.stderr == "error: ddpg.gamma=1.5 must be in (0, 1]\n" and result.stdout == ""
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize("args, message", [  # in-process: the CLI's handling of ConfigError is tested above
    (["swarm.accept=sometimes"], "swarm.accept='sometimes' is not a rule; valid: always, verified"),
    (["swarm.accept_episodes=0"], "swarm.accept_episodes=0 must be >= 1"),
    (["swarm.critic_update=maybe"], "swarm.critic_update: Value 'maybe' is not a valid bool"),
    (["swarm.critic_episodes=0"], "swarm.critic_episodes=0 must be >= 1"),
    (["swarm.critic_adam=sometimes"], "swarm.critic_adam='sometimes' is not a choice; valid: persist, reset"),
    (["swarm.patience=0"], "swarm.patience=0 must be >= 1"),
    (["swarm.reuse=all"], "swarm.reuse='all' is not a choice; valid: none, ppo_batch"),
    (["swarm.reuse=ppo_batch", "swarm.iterations=0"], "swarm.reuse=ppo_batch needs the swarm on"),
    (["swarm.stop_at_return=high"], "swarm.stop_at_return: Value 'high' of type 'str' could not be converted to Float"),
    (["eval_every=-1"], "eval_every=-1 must be >= 0"),
    (["algo=ahpso_ppo", "eval_every=7"], "eval_every=7 must be a multiple of swarm.interval=5"),
])
def test_swarm_choices_are_checked(args, message):
    from ahpso_jax import config

    with pytest.raises(config.ConfigError) as err:
        config.load(args)
    assert message in str(err.value) and "\n" not in str(err.value)


def test_existing_run_dir_is_refused(cli, tmp_path):
    (tmp_path / "taken").mkdir()
    (tmp_path / "taken" / "keep.txt").write_text("mine")
    result = cli(*TINY, "run_dir=taken")
    assert result.returncode == 2 and "already exists" in result.stderr
    assert [p.name for p in (tmp_path / "taken").iterdir()] == ["keep.txt"]


def test_help_lists_keys(cli):
    result = cli("--help")
    assert result.returncode == 0 and "ppo.clip_eps=0.2" in result.stdout
    for key in ("swarm.method=ahpso", "swarm.critic_update=True", "swarm.accept=always", "swarm.accept_episodes=10"):
        assert key in result.stdout


def test_purejaxrl_preset_is_its_network_loss_and_budget():
    from ahpso_jax import config

    cfg = config.load(["preset=purejaxrl_cartpole"])
    assert (cfg.env, cfg.algo, cfg.total_timesteps) == ("cartpole", "ppo", 500_000)
    assert list(cfg.network.actor_hidden) == [64, 64] and list(cfg.network.critic_hidden) == [64, 64]
    p = cfg.ppo
    assert (p.num_envs, p.num_steps, p.update_epochs, p.num_minibatches, p.lr, p.clip_value) == (4, 128, 4, 4, 2.5e-4,
                                                                                                  True)
    assert config.load(["preset=purejaxrl_cartpole", "ppo.lr=1e-3"]).ppo.lr == 1e-3  # the command line wins
    with pytest.raises(config.ConfigError, match="preset='nope' is not a preset; valid: purejaxrl_cartpole"):
        config.load(["preset=nope"])


@pytest.mark.slow
def test_parallel_launches_get_their_own_run_dirs(tmp_path):
    """Two runs started together: default names differ; two runs given the same run_dir never share it: the
    second is refused in one line if the first had claimed it by then, or goes to `<run_dir>-2` with a warning."""
    import subprocess
    import sys

    from conftest import ROOT, cli_env

    def launch(*args):
        return subprocess.Popen([sys.executable, "-m", "ahpso_jax.train", *TINY, "progress=false", *args], cwd=tmp_path,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                env={**cli_env(), "PYTHONPATH": str(ROOT)})

    procs = [launch("seed=0"), launch("seed=0")]
    outs = [p.communicate(timeout=300) for p in procs]
    assert [p.returncode for p in procs] == [0, 0], [o[1][-2000:] for o in outs]
    defaults = sorted(p.name for p in (tmp_path / "runs").iterdir())
    assert len(defaults) == 2 and all(name.startswith("cartpole-ppo-") for name in defaults)

    procs = [launch("run_dir=same"), launch("run_dir=same")]
    outs = [p.communicate(timeout=300) for p in procs]
    codes = sorted(p.returncode for p in procs)
    errors = "".join(err for _, err in outs)
    assert "Traceback" not in errors
    assert (tmp_path / "same" / "summary.json").exists() and not (tmp_path / "same" / "INCOMPLETE").exists()
    if codes == [0, 0]:
        assert (tmp_path / "same-2" / "summary.json").exists()
        assert "warning: run_dir 'same' was taken by another run; this run goes to 'same-2'" in errors
    else:
        assert codes == [0, 2] and "error: run_dir='same' already exists and is not empty" in errors
        assert not (tmp_path / "same-2").exists()


@pytest.mark.slow
def test_a_gymnax_run_is_named_flat_and_renders_without_a_pose(tmp_path, monkeypatch):
    """env=gymnax/<id> through the CLI (in process): the default run directory has no '/' from the
    env name, and `render` draws the observation and action over the episode (no pose to draw)."""
    from PIL import Image

    from ahpso_jax import train
    from ahpso_jax.render import POSE, render_run

    monkeypatch.chdir(tmp_path)
    assert train.main(["env=gymnax/Pendulum-v1", "algo=ppo", "total_timesteps=2048", "ppo.num_envs=4",
                       "ppo.num_steps=64", "ppo.num_minibatches=4", "eval_episodes=2",
                       "max_episode_steps=50", "progress=false"]) == 0
    (run,) = (tmp_path / "runs").iterdir()
    assert run.name.startswith("gymnax-Pendulum-v1-ppo-") and (run / "summary.json").is_file()
    assert "gymnax/Pendulum-v1" not in POSE
    path, total = render_run(run, tmp_path / "pendulum.gif")
    assert Image.open(path).n_frames == 26  # 51 observations (50 steps and the start), every second drawn
    assert -1000 < total < 0
