"""`python -m ahpso_jax.evaluate run_dir=RUN [episodes=32] [seed=0] [render=PATH.gif] [seed_index=0] [knob=value ...]`

Plays every seed's saved actor (any algo) deterministically for `episodes`
episodes, the same start states for every seed (drawn from `seed`), and prints
each seed's mean and std return and their mean. The knobs perturb the env as
`ahpso_jax.envs.make` does: pole_mass_scale, pole_length_scale, obs_noise,
action_noise. `render=PATH.gif` also draws one episode of seed `seed_index`
(ahpso_jax/render.py).

Exit status 0, or 2 on bad input (one line naming the key and what is valid).
"""

from __future__ import annotations

import sys

from ahpso_jax import host_devices

host_devices.split_cpu()  # before JAX starts: seeds sharded over one device per core, as in training

ENV_KNOBS = ("pole_mass_scale", "pole_length_scale", "obs_noise", "action_noise")
KEYS = {"run_dir": str, "episodes": int, "seed": int, "render": str, "seed_index": int,
        **{k: float for k in ENV_KNOBS}}


class BadInput(ValueError):
    pass


def parse(argv: list[str]) -> dict:
    options = {"episodes": 32, "seed": 0, "seed_index": 0}
    for item in argv:
        key, sep, value = item.partition("=")
        if not sep:
            raise BadInput(f"bad argument {item!r}: arguments are key=value, e.g. run_dir=runs/my-run")
        if key not in KEYS:
            raise BadInput(f"unknown key {key!r}; valid: {', '.join(KEYS)}")
        try:
            options[key] = KEYS[key](value)
        except ValueError:
            raise BadInput(f"{key}={value!r} is not a{'n integer' if KEYS[key] is int else ' number'}") from None
    if "run_dir" not in options:
        raise BadInput("run_dir= is required: the run directory to evaluate")
    if options["episodes"] < 1:
        raise BadInput(f"episodes={options['episodes']} must be >= 1")
    return options


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if any(a in ("-h", "--help") for a in argv):
        print(__doc__.strip())
        return 0
    from ahpso_jax.run import run_dir as run_dir_lib
    from ahpso_jax.policy import evaluate_run

    try:
        options = parse(argv)
        run_dir_lib.require_complete(options["run_dir"])
        knobs = {k: options[k] for k in ENV_KNOBS if k in options}
        returns = evaluate_run(options["run_dir"], episodes=options["episodes"], seed=options["seed"], **knobs)
    except (BadInput, ValueError) as err:
        print(f"error: {str(err).splitlines()[0]}", file=sys.stderr)
        return 2
    cfg = run_dir_lib.load_config(options["run_dir"])
    setting = ", ".join(f"{k}={v}" for k, v in knobs.items()) or "the task as trained"
    print(f"{cfg.algo} on {cfg.env} ({setting}), {options['episodes']} deterministic episodes per seed:")
    for i, row in enumerate(returns):
        print(f"  seed {cfg.seed + i}: {row.mean():.1f} +- {row.std():.1f}")
    means = returns.mean(axis=1)
    print(f"  mean over {len(means)} seed(s): {means.mean():.1f} (std across seeds {means.std():.1f})")
    if "render" in options:
        from ahpso_jax.render import render_run

        try:
            path, total = render_run(options["run_dir"], options["render"], options["seed_index"], options["seed"])
        except ValueError as err:
            print(f"error: {err}", file=sys.stderr)
            return 2
        print(f"rendered seed {cfg.seed + options['seed_index']}'s episode (return {total:.0f}) to {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
