"""The docs say what the committed data shows.

Each headline number of README.md's result section and of docs/results.md's main tables is
recomputed here from the committed per-seed files under experiments/results/ (arithmetic only: no
run, so it holds on any CPU), formatted as the doc writes it, and must appear in the doc word for
word. Change a number in a doc, or a value in a results file, and the test fails. Every results
file must also carry its stamp (`experiments/common.py`).
"""

from __future__ import annotations

import collections
import functools
import json
import sys
from pathlib import Path

import numpy as np
import pytest

from ahpso_jax import stats

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "experiments" / "results"
TRAP_BUDGET = 1_000_000  # trap_study.BUDGET: the real env steps within which a seed must solve
sys.path.insert(0, str(ROOT / "experiments"))
from common import read_csv, read_csv_stamp  # noqa: E402


def table(path: Path, key: str = "run") -> dict:
    """{key value: {column: array over the file's rows of it}} of a stamped per-seed CSV."""
    _, rows = read_csv(path)
    out: dict = {}
    for r in rows:
        group = out.setdefault(r[key] if isinstance(key, str) else tuple(r[k] for k in key), {})
        for column, value in r.items():
            try:
                group.setdefault(column, []).append(float(value) if value != "" else np.nan)
            except ValueError:
                pass
    return {k: {c: np.array(v) for c, v in cols.items()} for k, cols in out.items()}


def paired(x, y) -> str:
    """`P [low, high]` as the docs write a paired share (stats.paired_improvement, its seed and reps)."""
    point, low, high, _ = stats.paired_improvement(x, y)
    return f"{point:.2f} [{low:.2f}, {high:.2f}]"


def ratio(x, y) -> str:
    """The IQM of x over the IQM of y, rounded as the docs quote a cost ratio (the 75 of `~75x`)."""
    return f"{stats.iqm(x) / stats.iqm(y):.0f}"


def doc(name: str) -> str:
    return " ".join((ROOT / name).read_text().split())  # line breaks as spaces: claims wrap


@functools.cache
def fig5():
    return table(RESULTS / "fig5_cartpole" / "per_seed.csv")


@functools.cache
def fig6():
    return table(RESULTS / "fig6_inverted_pendulum" / "per_seed.csv")


@functools.cache
def swarm_study(study: str):
    return table(RESULTS / study / "per_seed.csv", key=("task", "variant"))


# the swarm study's five tasks, in its order
SWARM_TASKS = ("cartpole", "inverted_pendulum", "gymnax/Pendulum-v1", "gymnax/Acrobot-v1", "gymnax/MountainCarContinuous-v0")


def versus_ppo(study: str, task: str, variant: str, column: str, baseline: str = "ppo") -> str:
    """P(variant > baseline, PPO unless named) [CI] of a swarm study's column, on the seeds where both have a number."""
    x, y = swarm_study(study)[task, variant][column], swarm_study(study)[task, baseline][column]
    ok = np.isfinite(x) & np.isfinite(y)
    return paired(x[ok], y[ok])


def study_row(study: str, task: str, variant: str) -> str:
    """A row of one of results.md's layer-unit tables: real steps a phase, the training return at B (IQM over the
    seeds with a number) and at PPO's seconds, each paired against PPO."""
    x = swarm_study(study)[task, variant]
    at_b = x["return_at_1.0B"]
    ok = np.isfinite(at_b)
    ppo = variant == "ppo"
    cells = ["" if ppo else phase_steps(study, task, variant),
             (f"{stats.iqm(at_b[ok]):,.0f}" + (f" ({ok.sum()} seeds)" if ok.sum() < len(at_b) else "")) if ok.any()
             else "n/a",
             "" if ppo else versus_ppo(study, task, variant, "return_at_1.0B") if ok.any() else "n/a",
             f"{stats.iqm(x['return_at_ppo_seconds']):,.0f}",
             "" if ppo else versus_ppo(study, task, variant, "return_at_ppo_seconds")]
    return f"| {task} | {variant} | " + " | ".join(cells) + " |"


def search_versus_control(study: str) -> str:
    """results.md's sentence on a study's `lean_reuse_layer` paired against the control (the same phase
    with no search) at B, task by task."""
    names = {"inverted_pendulum": "the pendulum"}  # as the doc names it; the rest by their ids, less "gymnax/"
    cells = [f"{versus_ppo(study, task, 'lean_reuse_layer', 'return_at_1.0B', baseline='reuse_no_search')} on "
             f"{names.get(task, task.removeprefix('gymnax/'))}" for task in SWARM_TASKS]
    return ", ".join(cells[:-1]) + " and " + cells[-1]


def reuse_units_cost() -> str:
    """results.md's comparison of lean_reuse's real steps a phase in layer and in parameter units (the
    8-seed screens: the exact-stop rerun for cartpole and the pendulum, the first screen for the rest)."""
    def steps(study, task, variant):
        return int(phase_steps(study, task, variant).replace(",", ""))

    def pair(task, before):
        return steps("swarm_study_reuse_layer", task, "lean_reuse_layer"), steps(before, task, "lean_reuse")

    (c, c0), (p, p0) = pair("cartpole", "swarm_study_exact_stop"), pair("inverted_pendulum", "swarm_study_exact_stop")
    (v, v0), (a, a0) = pair("gymnax/Pendulum-v1", "swarm_study"), pair("gymnax/Acrobot-v1", "swarm_study")
    m, m0 = pair("gymnax/MountainCarContinuous-v0", "swarm_study")
    return (f"`lean_reuse` spends {c:,} real steps a phase on cartpole against {c0:,}, {p:,} against {p0:,} on the "
            f"pendulum and {v:,} against {v0:,} on Pendulum-v1; on Acrobot-v1 {100 * a / a0 - 100:.0f}% more "
            f"({a:,} against {a0:,}) and on MountainCarContinuous-v0 {100 * m / m0 - 100:.0f}% more ({m:,} against {m0:,})")


def seeds_at_b(study: str, task: str, variant: str) -> str:
    """"k of n" seeds with a return at B; the doc adds that every seed holds the task's 500 at B/2."""
    x = swarm_study(study)[task, variant]
    assert (x["return_at_0.5B"] == 500).all(), "results.md: all hold 500 at B/2"
    ok = np.isfinite(x["return_at_1.0B"])
    return f"has a return at B on {ok.sum()} of {len(ok)} seeds"


def phase_steps(study: str, task: str, variant: str) -> str:
    """A swarm study's "real steps per phase" cell for (task, variant), from its table.md (the
    per-seed file has no phase column)."""
    text = (RESULTS / study / "table.md").read_text()
    row = next(line for line in text.splitlines() if line.startswith(f"| {task} (") and f"| {variant} |" in line)
    return row.strip("|").split("|")[-2].strip()


def stability_file(study: str, suffix: str) -> Path:
    """A stability study's one `stability_<env><suffix>` file: the main study's, or `study`'s folder's."""
    (path,) = (RESULTS / study).glob(f"stability_*{suffix}")
    return path


def device(study: str = ".") -> str:
    """The CPU a stability study ran on, from its per-seed file's stamp."""
    return read_csv_stamp(stability_file(study, ".csv"))["device"]


@functools.cache
def stability(study: str = "."):
    """The stability study's per-seed file: the main one, or `study`'s folder (stability_candidates)."""
    return table(stability_file(study, ".csv"))


def committed_curves(path: Path, column: str) -> dict:
    """{run: (its PPO iterations [iterations], `column` [iterations, seeds], NaN where empty)} of a
    study's committed curves file (one row per run, seed and iteration)."""
    _, rows = read_csv(path)
    runs: dict = {}
    for r in rows:
        runs.setdefault(r["run"], {}).setdefault(int(r["seed"]), []).append(
            (int(r["iteration"]), float(r[column] or "nan")))
    return {run: (np.array([i for i, _ in seeds[min(seeds)]]), np.array([[v for _, v in seeds[s]] for s in sorted(seeds)]).T)
            for run, seeds in runs.items()}


@functools.cache
def stability_curves(study: str = ".") -> dict:
    """{run: training return [iterations, seeds]} of a stability study, forward-filled as the study reads them."""
    from ahpso_jax.run.run_dir import forward_fill

    curves = committed_curves(stability_file(study, "_curves.csv.gz"), "return_mean")
    return {run: forward_fill(x) for run, (_, x) in curves.items()}


def fell(run: str, study: str = ".") -> str:
    f = stability(study)[run]["fell"]
    return f"{int(np.nansum(f))} of {int(np.isfinite(f).sum())}"


def stability_row(run: str, study: str = ".") -> str:
    """A row of results.md's stability tables, from the per-seed file."""
    x, ppo = stability(study)[run], stability(study)["ppo"]
    point, low, high = stats.iqm_ci(x["share_below"][np.isfinite(x["share_below"])])
    versus = "" if run == "ppo" else paired(-x["share_below"], -ppo["share_below"])
    return (f"{fell(run, study)} | {point:.2f} [{low:.2f}, {high:.2f}] | {np.nanmax(x['longest_dip']):.0f} | "
            f"{np.nanmin(x['lowest']):.0f} | {versus} |")


# the candidate fixes of each round (experiments/results/<study>), the rows of results.md's tables
STABILITY_CANDIDATES = {
    "stability_candidates": ("ahpso_ppo:stochastic", "ahpso_ppo:episodes4", "ahpso_ppo:critic_episodes16"),
    "stability_candidates2": ("ahpso_ppo:stochastic_verified", "ahpso_ppo:stochastic_episodes4",
                              "ahpso_ppo:skip_above450"),
    "stability_candidates3": ("ahpso_ppo:hold2", "ahpso_ppo:hold5", "ahpso_ppo:stochastic_verified_hold2"),
}
# the fourth round, the step's units and size, and its control of the size alone
STABILITY_ROUND4 = {
    "stability_candidates4": ("ahpso_ppo:layer", "ahpso_ppo:layer_stochastic_verified", "ahpso_ppo:half_steps"),
    "stability_candidates4_size": ("ahpso_ppo:quarter_steps", "ahpso_ppo:sixteenth_steps"),
}
# the fourth round's rules on fresh seeds (16-31), beside PPO and the shipped hybrid
STABILITY_CONFIRM = ("stability_candidates4_confirm", ("ahpso_ppo", "ahpso_ppo:layer", "ahpso_ppo:layer_stochastic_verified"))
# the layer units on cartpole, beside PPO and the hybrid in parameter units (its `ahpso_ppo`, the default then)
STABILITY_CARTPOLE = "stability_cartpole_layer"


def first_solve(run: str, study: str = ".") -> float:
    """The median over seeds of the PPO iteration of a run's first training return of 500."""
    return float(np.median(stats.first_sustained(stability_curves(study)[run], 500, 1) + 1))


def late_falls(run: str, start: int = 60) -> str:
    """From PPO iteration `start` on: seeds below 450, the run's and PPO's, and P(the run's share is lower)."""
    c = stability_curves()
    h, p = (c[k][start:] < 450 for k in (run, "ppo"))
    return (f"From PPO iteration {start} on it falls on {h.any(axis=0).sum()} seeds against PPO's {p.any(axis=0).sum()} "
            f"(paired P = {paired(-h.mean(axis=0), -p.mean(axis=0))}")


def first_solves(run: str) -> str:
    h, p = (first_solve(k) for k in (run, "ppo"))
    return f"first reaches 500 at iteration {h:g} (the median over seeds; PPO at {p:g})"


@functools.cache
def greedy(figure: str = "fig6_inverted_pendulum") -> dict:
    """{run: (the PPO iterations of its evaluations, evaluation return [evaluations, seeds])} from
    a figure's curves, the rows reproduce.py reads the greedy policy's hold from (`stats.evaluations`)."""
    curves = committed_curves(RESULTS / figure / "curves.csv.gz", "eval_return")
    return {run: (iterations[np.isfinite(x).all(axis=1)], stats.evaluations(x)) for run, (iterations, x) in curves.items()}


def greedy_holds() -> str:
    """results.md: the greedy policy's hold on the pendulum, the hybrid's and PPO's."""
    held = {k: stats.after_first_solve(greedy()[k][1], 500, 450) for k in ("ahpso_ppo", "ppo")}
    first = {k: np.median(greedy()[k][0][stats.first_sustained(greedy()[k][1], 500, 1)]) for k in held}
    h, p = held["ahpso_ppo"], held["ppo"]
    return (f"falls below 450 on {int(np.nansum(h['fell']))} of {int(np.isfinite(h['fell']).sum())} seeds "
            f"(lowest {np.nanmin(h['lowest']):.0f}), PPO's on {int(np.nansum(p['fell']))} of "
            f"{int(np.isfinite(p['fell']).sum())}; the hybrid's first scores 500 at PPO iteration "
            f"{first['ahpso_ppo']:g} (the median over seeds; PPO's at {first['ppo']:g})")


@functools.cache
def trap(study: str = "trap_ppo"):
    return table(RESULTS / study / "per_seed.csv", key="setting")


def trap_row(setting: str, study: str = "trap_ppo") -> str:
    """A row of results.md's trap table, from the per-seed file (solved, and two IQM [CI] columns)."""
    x = trap(study)[setting]
    cells = [f"{int(x['solved'].sum())}/{len(x['solved'])}"] + [
        "{:,.1f} [{:,.1f}, {:,.1f}]".format(*stats.iqm_ci(x[c])) for c in ("final_eval_return", "best_training_return")]
    return " | ".join(cells) + " |"


def trap_found_the_flag() -> str:
    best = trap()["mcc_gymnax_blines"]["best_training_return"]
    found = best[best > 0]
    when = trap()["mcc_gymnax_blines"]["iteration_of_best"][best > 0]
    return (f"on {len(found)} of {len(best)} seeds some iteration's finished episodes reached it (a best training "
            f"return of {found.min():.0f} to {found.max():.0f}), each time by PPO iteration {when.max():.0f} of 1,953")


def trap_never_evaluated_at_the_flag() -> str:
    _, rows = read_csv(RESULTS / "trap_ppo" / "curves.csv.gz")
    evals = [float(r["eval_return"]) for r in rows if r["setting"] == "mcc_gymnax_blines" and r["eval_return"]]
    assert len(evals) >= 16 * 39  # every seed's evaluation every 50 iterations and at the end
    return "No deterministic evaluation of any seed reaches it." if max(evals) < 90 else "an evaluation reached it"


@functools.cache
def trap_study(study: str = "trap_study") -> dict:
    return table(RESULTS / study / "per_seed.csv", key="variant")


def trap_study_row(variant: str, study: str = "trap_study") -> str:
    """A row of results.md's trap-study table: solved, P(solved) against PPO (marked where its CI
    clears 0.5), the real env steps to solve, the final evaluation return and the phase's real steps."""
    x, ppo = trap_study(study)[variant], trap_study(study)["ppo"]
    n = len(x["solved"])
    cells = [f"{int(x['solved'].sum())}/{n}"]
    point, low, high, _ = stats.paired_improvement(x["solved"], ppo["solved"])
    cells.append("" if variant == "ppo" else f"{point:.2f} [{low:.2f}, {high:.2f}]" + (" **+**" if low > 0.5 else ""))
    to_solve = x["env_steps_to_solve"][np.isfinite(x["env_steps_to_solve"])]
    cells.append("{:,.0f} [{:,.0f}, {:,.0f}]".format(*stats.iqm_ci(to_solve)) if len(to_solve) else "n/a")
    cells.append("{:,.1f} [{:,.1f}, {:,.1f}]".format(*stats.iqm_ci(x["final_eval_return"])))
    phase = x["phase_env_steps"]
    cells.append("{:,.0f} [{:,.0f}, {:,.0f}]".format(*stats.iqm_ci(phase)) if phase.any() else "")
    return " | ".join(cells) + " |"


def trap_search_vs_no_search(variant: str, study: str = "trap_study") -> str:
    x = trap_study(study)
    return f"P = {paired(x[variant]['solved'], x['no_search']['solved'])}"


def phase_found(variant: str, study: str = "trap_study") -> str:
    g = trap_study(study)[variant]["phase_gbest_return"]
    return f"{int((g >= 90).sum())} of {len(g)}"


def at_treasure(x: dict) -> np.ndarray:
    """Per seed of a DeepSea run: its final deterministic evaluation is at the treasure (>= 0.9)."""
    return x["final_eval_return"] >= 0.9


def deepsea_holds() -> str:
    """results.md: how many seeds end at DeepSea's treasure (final deterministic return >= 0.9)."""
    end = {v: int(at_treasure(x).sum()) for st in ("trap_study_deepsea", "trap_study_deepsea_gain")
           for v, x in trap_study(st).items()}
    solved = trap_study("trap_study_deepsea")["explore"]["solved"]
    kept = at_treasure(trap_study("trap_study_deepsea")["explore"])
    assert not (kept & (solved == 0)).any()  # every seed that ends at the treasure solved it first
    return (f"explore's final deterministic return is 0.99 on {end['explore']} of 16 seeds (PPO's on {end['ppo']}); "
            f"the other {int(solved.sum()) - end['explore']} solved seeds fall back to going left later in the run "
            f"and end there. The sharper the logits, the more fall: x 10 holds {end['explore_adopt10']} of 16 at the "
            f"end, x 30 {end['explore']}, x 100 {end['explore_adopt100']}.")


def deepsea_ppo_falls() -> str:
    """results.md: PPO's own solved DeepSea seeds that end away from the treasure."""
    x = trap("trap_ppo_deepsea")
    cells = []
    for n in (8, 10):
        v = x[f"deepsea{n}_gymnax_blines"]
        fell = int(((v["solved"] == 1) & ~at_treasure(v)).sum())
        cells.append(f"{fell} of {int(v['solved'].sum())}")
    return f"of its own solved seeds, {cells[0]} end going left at size 8 and {cells[1]} at size 10"


def deepsea_hold_study() -> str:
    """results.md: trap_study_deepsea_hold's solved seeds that end at the treasure, against explore's."""
    x, e = trap_study("trap_study_deepsea_hold"), trap_study("trap_study_deepsea")["explore"]
    end = {v: at_treasure(x[v]).astype(float) for v in ("explore_lr1e-4", "explore_ent05")}
    solved = {v: int(x[v]["solved"].sum()) for v in end}
    assert all(not (end[v] * (1 - x[v]["solved"])).any() for v in end)  # every seed at the treasure solved first
    ps = {paired(end[v], at_treasure(e).astype(float)) for v in end}
    assert len(ps) == 1, ps  # the doc gives one P for both
    return (f"With lr 1e-4 {'all ' if int(end['explore_lr1e-4'].sum()) == solved['explore_lr1e-4'] else ''}"
            f"{solved['explore_lr1e-4']} solved seeds end at the treasure; with entropy 0.05, "
            f"{int(end['explore_ent05'].sum())} of {solved['explore_ent05']}. Against explore's "
            f"{int(at_treasure(e).sum())} of 16 ending there, P = {ps.pop()} for each")


def deepsea_hold_confirmed() -> str:
    """results.md: on seeds 16-31, the hold variants' solved seeds that end at the treasure, and over
    all 32 seeds explore_lr1e-4's against explore's and PPO's."""
    x = trap_study("trap_study_deepsea_hold_confirm")
    before, after = trap_study("trap_study_deepsea_hold"), trap_study("trap_study_deepsea_confirm")
    end = {v: int(at_treasure(x[v]).sum()) for v in ("explore_lr1e-4", "explore_ent05")}
    solved = {v: int(x[v]["solved"].sum()) for v in end}
    lr = np.concatenate([at_treasure(before["explore_lr1e-4"]), at_treasure(x["explore_lr1e-4"])]).astype(float)
    explore = np.concatenate([at_treasure(trap_study("trap_study_deepsea")["explore"]),
                              at_treasure(after["explore"])]).astype(float)
    ppo = np.concatenate([at_treasure(trap_study("trap_study_deepsea")["ppo"]), at_treasure(after["ppo"])])
    return (f"With lr 1e-4 again {'every' if end['explore_lr1e-4'] == solved['explore_lr1e-4'] else 'not every'} "
            f"solved seed, {end['explore_lr1e-4']} of {solved['explore_lr1e-4']}, ends at the treasure; with "
            f"entropy 0.05, {end['explore_ent05']} of {solved['explore_ent05']}. Over the 32 seeds explore_lr1e-4 "
            f"ends at the treasure on {int(lr.sum())} (explore on {int(explore.sum())}, PPO on {int(ppo.sum())} of "
            f"32): against explore, P = {paired(lr, explore)}")


def fewer_steps(x: dict) -> np.ndarray:
    """A trap-study score where higher is fewer real env steps to solve (an unsolved seed: the lowest)."""
    return -np.nan_to_num(x["env_steps_to_solve"], nan=2 * TRAP_BUDGET)


def mc_row(variant: str) -> str:
    """A row of results.md's MountainCar-v0 table: solved, P(fewer real env steps to solve) against
    PPO, the real env steps to solve, the final evaluation return and the phase's real steps."""
    x, ppo = trap_study("trap_study_mc")[variant], trap_study("trap_study_mc")["ppo"]
    cells = [f"{int(x['solved'].sum())}/{len(x['solved'])}", "" if variant == "ppo" else paired(fewer_steps(x),
                                                                                              fewer_steps(ppo))]
    cells.append("{:,.0f} [{:,.0f}, {:,.0f}]".format(*stats.iqm_ci(x["env_steps_to_solve"])))
    cells.append("{:,.1f} [{:,.1f}, {:,.1f}]".format(*stats.iqm_ci(x["final_eval_return"])))
    phase = x["phase_env_steps"]
    cells.append("{:,.0f} [{:,.0f}, {:,.0f}]".format(*stats.iqm_ci(phase)) if phase.any() else "")
    return " | ".join(cells) + " |"


def mc_found() -> str:
    """results.md: MountainCar-v0's phase reaches the flag (fitness >= -110 + the weight 10); the best
    start draw reaches it (a fitness above -200 + 10: the episode ended at the flag)."""
    x = trap_study("trap_study_mc")
    found = int((x["explore"]["phase_gbest_return"] >= -100).sum())
    assert (x["explore_unsharpened"]["phase_gbest_return"] == x["explore"]["phase_gbest_return"]).all()
    draws = x["no_search"]["phase_gbest_return"]
    return (f"{found} of 16 seeds; the best of the start draws alone (no_search) reaches the flag on "
            f"{int((draws > -190).sum())} of 16, within -110 on {int((draws >= -100).sum())}.")


def mc_ppo_first_flag() -> str:
    """results.md: the real env steps by which PPO's training return first rises above -200 (an
    episode ended at the flag), over the seeds of trap_study_mc's committed curves."""
    _, rows = read_csv(RESULTS / "trap_study_mc" / "curves.csv.gz")
    first = {}
    for r in rows:
        if r["variant"] == "ppo" and r["return_mean"] and float(r["return_mean"]) > -200:
            first.setdefault(r["seed"], int(r["env_steps"]))
    assert len(first) == 16
    return (f"PPO alone first ends an episode at the flag (a training return above -200) within "
            f"{min(first.values()):,} to {max(first.values()):,} real env steps on every seed")


def mc_preserve() -> str:
    """results.md: MountainCar-v0 with ppo.normalize_obs_preserve=true (trap_study_mc_preserve)."""
    x, zoo = trap_study("trap_study_mc_preserve"), trap_study("trap_study_mc")
    for k in zoo["ppo"]:
        np.testing.assert_array_equal(x["ppo"][k], zoo["ppo"][k], err_msg=k)
    n = {v: int(x[v]["solved"].sum()) for v in ("ppo_preserve", "explore_preserve", "no_search_preserve")}
    return (f"PPO alone solves {n['ppo_preserve']} of 16 (P(solved) against RL Zoo's PPO "
            f"{paired(x['ppo_preserve']['solved'], x['ppo']['solved'])}); the phase lifts that to "
            f"{n['explore_preserve']} of 16 (against ppo_preserve P = "
            f"{paired(x['explore_preserve']['solved'], x['ppo_preserve']['solved'])}, against no_search_preserve, "
            f"{n['no_search_preserve']} of 16, P = "
            f"{paired(x['explore_preserve']['solved'], x['no_search_preserve']['solved'])}), still short of RL Zoo's "
            f"PPO (P = {paired(x['explore_preserve']['solved'], x['ppo']['solved'])})")


def mc_readme() -> str:
    """README: the phase finds the flag, and explore's P(fewer real steps to solve) against PPO does not
    lie above 0.5."""
    x = trap_study("trap_study_mc")
    low = stats.paired_improvement(fewer_steps(x["explore"]), fewer_steps(x["ppo"]))[1]
    found = int((x["explore"]["phase_gbest_return"] >= -100).sum())
    return (f"a phase from fresh actors finds the flag on {found} of 16 seeds "
            + ("without PPO solving any sooner" if low <= 0.5 else "and PPO solves sooner"))


def mc_versus() -> str:
    x = trap_study("trap_study_mc")
    return (f"P = {paired(fewer_steps(x['explore']), fewer_steps(x['ppo']))}, against no_search "
            f"{paired(fewer_steps(x['explore']), fewer_steps(x['no_search']))}")


@functools.cache
def peers() -> dict:
    """bench_peers.json's medians over the rounds, per program."""
    return json.loads((RESULTS / "bench_peers.json").read_text())["median"]


def peer_split() -> str:
    """performance.md: bench_peers --split's epoch and rest costs, and what 1.5x Rejax would need."""
    f = json.loads((RESULTS / "bench_peers_split.json").read_text())["fits"]
    ours, pj, rj = f["ours"], f["PureJaxRL"], f["Rejax"]
    gap = {n: (4 * (x["ms_per_epoch"] - ours["ms_per_epoch"]), x["ms_rest_of_iteration"] - ours["ms_rest_of_iteration"])
           for n, x in (("pj", pj), ("rj", rj))}
    need = (rj["ms_per_iteration"]["4"] / 1.5 - ours["ms_rest_of_iteration"]) / 4
    level = (f"{100 * (rj['ms_per_epoch'] / ours['ms_per_epoch'] - 1):.0f}-"
             f"{100 * (pj['ms_per_epoch'] / ours['ms_per_epoch'] - 1):.0f}%")
    return (f"An epoch of updates costs ours {ours['ms_per_epoch']:.3f} ms, PureJaxRL {pj['ms_per_epoch']:.3f} ms and "
            f"Rejax {rj['ms_per_epoch']:.3f} ms: level within {level}. The rest of an iteration costs ours "
            f"{ours['ms_rest_of_iteration']:.3f} ms against {pj['ms_rest_of_iteration']:.3f} ms and "
            f"{rj['ms_rest_of_iteration']:.3f} ms: {pj['ms_rest_of_iteration'] / ours['ms_rest_of_iteration']:.2f}x and "
            f"{rj['ms_rest_of_iteration'] / ours['ms_rest_of_iteration']:.2f}x. So about four fifths of the lead "
            f"({100 * gap['pj'][1] / sum(gap['pj']):.0f}% against PureJaxRL, {100 * gap['rj'][1] / sum(gap['rj']):.0f}% "
            f"against Rejax) is the rollout: the env state crossing steps packed and the few-rows actor on "
            f"`pairwise_dot` (below). The updates, {100 * 4 * ours['ms_per_epoch'] / ours['ms_per_iteration']['4']:.0f}% "
            f"of our iteration at 4 epochs, run within {level} of the peers' plain XLA (on the AVX-512 machine the "
            f"weight gradients as YNNPACK dots alone took our update step from 108 to 94 us, below). 1.5x Rejax's "
            f"{rj['ms_per_iteration']['4']:.3f} ms is {rj['ms_per_iteration']['4'] / 1.5:.3f} ms an iteration; with the "
            f"rest at {ours['ms_rest_of_iteration']:.3f} ms that leaves {need:.3f} ms an epoch, a minibatch step of "
            f"{need * 250:.0f} us against our {ours['minibatch_step_us']:.0f} us.")


def peer_ops() -> str:
    """performance.md: bench_peers --ops's launches per iteration, at 4 epochs, one epoch and the rest."""
    x = json.loads((RESULTS / "bench_peers_ops.json").read_text())
    rows = [("at 4 epochs", x["launches_per_iteration"]), ("one epoch", x["launches_one_epoch"]),
            ("the rest of an iteration", x["launches_rest"]),
            ("of which, at 4 epochs: buffer copies (`copy`)",
             {n: r["copy"] for n, r in x["launches_per_iteration_by_operation"].items()})]
    return "\n".join(f"| {label} | " + " | ".join(f"{row[n]:,.0f}" for n in ("ours", "PureJaxRL", "Rejax")) + " |"
                     for label, row in rows)


def deepsea_lr_readme() -> str:
    """README: explore_lr1e-4 over seeds 0-31, every solved seed at the treasure, against PPO's."""
    lr = [trap_study(st)["explore_lr1e-4"] for st in ("trap_study_deepsea_hold", "trap_study_deepsea_hold_confirm")]
    ppo = [trap_study(st)["ppo"] for st in ("trap_study_deepsea", "trap_study_deepsea_confirm")]
    end = sum(int(at_treasure(x).sum()) for x in lr)
    every = all((at_treasure(x) == (x["solved"] == 1)).all() for x in lr)
    return (f"{'every' if every else 'not every'} seed it solves ends at the treasure, {end} of 32 (PPO: "
            f"{sum(int(at_treasure(x).sum()) for x in ppo)} of 32;")


def deepsea_found() -> str:
    """results.md: the first phase's gbest holds the treasure (fitness >= 0.9 + the progress weight 1)."""
    x = trap_study("trap_study_deepsea")
    found = {v: int((x[v]["phase_gbest_return"] >= 1.9).sum()) for v in ("explore", "explore_unsharpened")}
    ret = int((x["explore_return"]["phase_gbest_return"] >= 0.9).sum())
    return (f"explore's phase reaches it on {found['explore']} of 16 seeds, and those {found['explore']} solve: "
            f"P = {paired(x['explore']['solved'], x['ppo']['solved'])} against PPO and P = "
            f"{paired(x['explore']['solved'], x['no_search']['solved'])} against no_search, so the swarm's moves, not "
            f"the fresh draws alone, find it. With the return alone as fitness the phase reaches it on {ret} of 16")


@pytest.mark.parametrize("study, variants", [("trap_study_deepsea_gain", ("ppo", "explore")),
                                             ("trap_study_deepsea_hold", ("ppo",)),
                                             ("trap_study_deepsea_hold_confirm", ("ppo", "explore"))])
def test_the_later_deepsea_studies_reran_ppo_and_explore_to_the_same_numbers(study, variants):
    reference = "trap_study_deepsea_confirm" if study == "trap_study_deepsea_hold_confirm" else "trap_study_deepsea"
    for variant in variants:
        for key, value in trap_study(reference)[variant].items():
            np.testing.assert_array_equal(trap_study(study)[variant][key], value, err_msg=f"{study} {variant} {key}")


def search_alone() -> str:
    """trap_study_stuck: the reruns of ppo and explore_40 are the study's, and what swarm_alone does."""
    x, before = trap_study("trap_study_stuck"), trap_study()
    for v in ("ppo", "explore_40"):
        for k in x[v]:
            np.testing.assert_array_equal(x[v][k], before[v][k], err_msg=f"{v} {k}")
    a = x["swarm_alone"]
    assert (a["phase_gbest_return"] >= 90).all()
    return (f"no seed's training return holds 90 (the best iteration's is {a['best_training_return'].max():.1f} at "
            f"most) and its deterministic return on fresh episodes is {stats.iqm(a['final_eval_return']):.1f} "
            f"({int((a['final_eval_return'] >= 90).sum())} of 16 seeds at 90 or more). explore_40 against swarm_alone: "
            f"P(solved) =\n  {paired(x['explore_40']['solved'], a['solved'])}")


def layer_scale_move() -> str:
    """trap_study_layer: its ppo and explore_40 are the study's per seed, and the first adopted actor's move."""
    x, before = trap_study("trap_study_layer"), trap_study()
    for v in ("ppo", "explore_40"):
        for k in before[v]:
            np.testing.assert_array_equal(x[v][k], before[v][k], err_msg=f"{v} {k}")
    return "explore_40's first adopted actor lies\n  {:.2f} [{:.2f}, {:.2f}] layer scales".format(
        *stats.iqm_ci(x["explore_40"]["phase_gbest_move"]))


def stuck_costs() -> str:
    s = trap_study("trap_study_stuck")["explore_stuck"]
    steps, final = s["phase_env_steps"] / 1e6, s["final_eval_return"]
    return (f"The phases take {steps.min():.1f}M to {steps.max():.1f}M real steps a seed, so {int(s['solved'].sum())} "
            f"of 16 seeds solve within 1M real steps, although every seed ends at the flag (final deterministic "
            f"returns {final.min():.1f} to {final.max():.1f})")


def stuck_quiet() -> str:
    """results.md: explore_stuck_quiet against explore_stuck (trap_study_stuck) on seeds 0-15: the same
    seeds solved at the same real steps, the phases' real steps a seed, and who ends at the flag."""
    q, before = trap_study("trap_study_stuck_quiet"), trap_study("trap_study_stuck")
    for k in trap_study()["ppo"]:
        np.testing.assert_array_equal(q["ppo"][k], trap_study()["ppo"][k], err_msg=k)
    a, b = q["explore_stuck_quiet"], before["explore_stuck"]
    _, rows = read_csv(RESULTS / "trap_study_stuck_quiet" / "curves.csv.gz")
    seeds = collections.defaultdict(list)
    for r in rows:
        if r["variant"] == "explore_stuck_quiet":
            seeds[int(r["seed"])].append((int(r["iteration"]), float(r["env_steps"]) - int(r["iteration"]) * 512,
                                          float(r["return_mean"]) if r["return_mean"] else np.nan))
    for recorded in seeds.values():  # the first return of 90 comes within the last phase's 50 held iterations
        recorded.sort()
        first = next(it for it, _, ret in recorded if ret >= 90)
        phase = max(it for (it, extra), (_, before_extra) in zip(((i, e) for i, e, _ in recorded[1:]),
                                                                 ((i, e) for i, e, _ in recorded[:-1]))
                    if extra > before_extra and it <= first)
        assert 0 < first - phase <= 50, (first, phase)
    np.testing.assert_array_equal(a["solved"], b["solved"])
    np.testing.assert_array_equal(a["env_steps_to_solve"], b["env_steps_to_solve"])
    return (f"It solves the same {int(a['solved'].sum())} seeds at the same real steps, and its phases cost "
            f"{a['phase_env_steps'].min() / 1e3:,.0f}k to {a['phase_env_steps'].max() / 1e3:,.0f}k real steps a seed "
            f"instead of {b['phase_env_steps'].min() / 1e6:.1f}M to {b['phase_env_steps'].max() / 1e6:.1f}M; but it "
            f"ends at the flag (a final deterministic return of 90 or more) on {int((a['final_eval_return'] >= 90).sum())}"
            f" of 16 seeds against explore_stuck's {int((b['final_eval_return'] >= 90).sum())} (paired P(a higher "
            f"final return) = {paired(a['final_eval_return'], b['final_eval_return'])})")


def stuck_phases() -> str:
    """explore_stuck's phases in its committed curves: a rise of the real steps beyond PPO's 512 an
    iteration between two recorded iterations (so two phases between records count as one)."""
    _, rows = read_csv(RESULTS / "trap_study_stuck" / "curves.csv.gz")
    seeds = collections.defaultdict(list)
    for r in rows:
        if r["variant"] == "explore_stuck":
            seeds[int(r["seed"])].append((int(r["iteration"]), float(r["env_steps"])))
    firsts, counts, costs = [], [], []
    for recorded in seeds.values():
        extra = [steps - it * 512 for it, steps in sorted(recorded)]
        jumps = [(it, b - a) for (it, _), a, b in zip(sorted(recorded), [0.0] + extra, extra) if b > a]
        firsts.append(jumps[0][0])
        counts.append(len(jumps))
        costs += [c for _, c in jumps]
    late = sorted(f for f in firsts if f >= 800)
    early = sorted(f for f in firsts if f < 800)
    return (f"the first phase runs at PPO iteration {late[0]} or {late[-1]} of 1,953 on {len(late)} of 16 seeds "
            f"({late[0] * 512 / 1e3:.0f}k-{late[-1] * 512 / 1e3:.0f}k real steps of PPO first; "
            f"{' and '.join(map(str, early))} on the other two). After the flag is "
            f"found it fires again and again, wherever the stochastic training return sits below 90 without rising: "
            f"the curves show at least {min(counts)} to {max(counts)} phases a seed, and "
            f"{np.mean(np.array(costs) < 30_000):.0%} of them cost under 30k real steps")


def hold_rows(variant: str) -> list[dict]:
    return [r for r in read_csv(RESULTS / "trap_adoption_hold.csv")[1] if r["variant"] == variant]


def hold_kept() -> str:
    """trap_adoption_hold: with actor_hold=50 the seeds whose phase found the flag solve; with 0 and 10
    none still reaches it at iteration 20."""
    at20 = {v: max(float(r["eval_at_20"]) for r in hold_rows(v) if found_the_flag(r))
            for v in ("fresh_preserve", "fresh_preserve_hold10")}
    held = hold_rows("fresh_preserve_hold50")
    found = [r for r in held if found_the_flag(r)]
    return (f"without the hold and with 10 iterations of it no seed's evaluation at iteration 20 reaches the flag "
            f"(at most {max(at20.values()):.1f}); with 50, the {len(found)} of {len(held)} seeds whose phase found "
            f"it all solve ({sum(r['solved'] == '1' for r in found)} of {len(found)}, final evaluations "
            + ", ".join(f"{float(r['final_eval_return']):.1f}" for r in found) + ")")


@functools.cache
def swarm_bench() -> dict:
    """{(bounds, problem, dim, algo): median final best f} of bench_swarm.csv."""
    _, rows = read_csv(RESULTS / "bench_swarm.csv")
    return {(r["bounds"], r["problem"], int(r["dim"]), r["algo"]): float(r["median"]) for r in rows}


def lowest_counts() -> str:
    """ahpso.md: in how many cells each optimiser has the lowest median."""
    b = swarm_bench()
    cells = sorted({k[:3] for k in b})
    best = [min(("ahpso", "ahpso_fixed", "pso"), key=lambda a: b[c + (a,)]) for c in cells]
    return (f"has the lowest median in {best.count('pso')} of the {len(cells)} cells; AHPSO as the paper writes it "
            f"in {best.count('ahpso') or 'none'}")


def trap_in_the_readme() -> str:
    """README: the seeds that end standing still (a final return within 1 of 0: no fuel spent, no
    flag) at both MountainCarContinuous settings, those whose episodes reached the flag, and
    MountainCar-v0's solved seeds."""
    still = min(int((abs(trap()[k]["final_eval_return"]) < 1).sum()) for k in ("mcc_rejax", "mcc_gymnax_blines"))
    found = int((trap()["mcc_gymnax_blines"]["best_training_return"] > 0).sum())
    return (f"ends standing still on {still} of 16 seeds (at gymnax-blines' setting it reaches the flag on {found} "
            f"seeds and leaves it again); discrete MountainCar-v0 is no trap at RL Zoo's setting "
            f"({int(trap()['mc_sb3_zoo']['solved'].sum())} of 16 solve)")


NOMINAL = {"pole_mass_scale": 1.0, "pole_length_scale": 1.0, "obs_noise": 0.0, "action_noise": 0.0}


def perturbed(figure: str, run: str) -> np.ndarray:
    """Per seed, a run's mean return over every perturbed setting (as reproduce.write_robustness
    averages them; NOMINAL is its unperturbed value of each knob)."""
    _, rows = read_csv(RESULTS / figure / "robustness.csv")
    by_seed: dict = {}
    for r in rows:
        if r["run"] == run and float(r["value"]) != NOMINAL[r["perturbation"]]:
            by_seed.setdefault(int(r["seed"]), []).append(float(r["return_mean"]))
    return np.array([np.mean(by_seed[s]) for s in sorted(by_seed)])


def adoption_rows(variant: str) -> list[dict]:
    """lab/trap_adoption.py's per-seed rows of one variant."""
    return [r for r in read_csv(RESULTS / "trap_adoption.csv")[1] if r["variant"] == variant]


def found_the_flag(row: dict) -> bool:
    """Whether a trap_adoption row's phase found a gbest that reached the flag (a return above 90)."""
    return float(row["phase_gbest_return"].rstrip("*")) > 90


def adoption_found(variant: str) -> str:
    """"k of n": the seeds whose phase's gbest reached the flag."""
    rows = adoption_rows(variant)
    return f"{sum(map(found_the_flag, rows))} of {len(rows)}"


def vs_same_steps(data, budget: int) -> tuple[str, str, str]:
    """AHPSO-PPO against PPO given its real env steps at a budget: (paired P, AHPSO-PPO's training
    return IQM, ppo:same_steps')."""
    x, y = data()["ahpso_ppo"][f"return_at_{budget}"], data()["ppo:same_steps"][f"return_at_{budget}"]
    return paired(x, y), f"{stats.iqm(x):.0f}", f"{stats.iqm(y):.0f}"


def figure_row(data, run: str, threshold: int, first: bool) -> str:
    """A row of results.md's Fig. 5 / Fig. 6 table: IQM [CI] of the final return, the mean evaluation
    return, (`first`: the PPO iterations to a first training return of `threshold`,) the iterations
    until it stays there for 20 (seeds that got there), the IQM of the real env steps to that, and
    the mean real env steps per seed."""
    x = data()[run]
    ci = "{:.0f} [{:.0f}, {:.0f}]".format
    cells = [ci(*stats.iqm_ci(x["final_return"])), ci(*stats.iqm_ci(x["mean_eval_return"]))]
    if first:
        cells.append(ci(*stats.iqm_ci(x[f"iterations_first_{threshold}"])))
    cells += [f"{ci(*stats.iqm_ci(x[f'iterations_stay20_{threshold}']))} "
              f"({int(x[f'reached_stay20_{threshold}'].sum())} of {len(x['final_return'])})",
              f"{stats.iqm(x[f'env_steps_stay20_{threshold}']):,.0f}", f"{np.mean(x['env_steps_total']):,.0f}"]
    return f"| {run} | " + " | ".join(cells) + " |"


def share(data, run: str, column: str) -> str:
    """IQM [CI] of a per-seed share column, three decimals (reproduce.py's holding tables)."""
    return "{:.3f} [{:.3f}, {:.3f}]".format(*stats.iqm_ci(data()[run][column]))


def robustness_row(env: str, figure: str) -> str:
    """A row of docs/results.md's robustness table: each run's mean perturbed return, IQM [CI], and
    P(an AHPSO-PPO seed beats a PPO seed)."""
    cells = (stats.iqm_ci(perturbed(figure, run)) for run in ("ppo", "ahpso_ppo", "ddpg"))
    p = stats.probability_of_improvement(perturbed(figure, "ahpso_ppo"), perturbed(figure, "ppo"))
    return (f"| {env} | " + " | ".join(f"{m:,.0f} [{lo:,.0f}, {hi:,.0f}]" for m, lo, hi in cells)
            + " | {:.2f} [{:.2f}, {:.2f}] |".format(*p[:3]))


def vs_ppo(data, column: str, fewer: bool = False) -> str:
    """`paired` of AHPSO-PPO against PPO on one per-seed column of `data()`; `fewer`: lower is better."""
    x, y = data()["ahpso_ppo"][column], data()["ppo"][column]
    return paired(-x, -y) if fewer else paired(x, y)


# (id, doc, the text it must hold, recomputed).
CLAIMS = [
    *((f"swarm_study_layer: {task} {variant}", "docs/results.md",
       functools.partial(study_row, "swarm_study_layer", task, variant))
      for task in SWARM_TASKS for variant in ("ppo", "ahpso", "ahpso_layer")),
    *((f"swarm_study_lean_layer: {task} {variant}", "docs/results.md",
       functools.partial(study_row, "swarm_study_lean_layer", task, variant))
      for task in SWARM_TASKS for variant in ("ppo", "lean", "lean_layer")),
    *((f"swarm_study_reuse_layer: {task} {variant}", "docs/results.md",
       functools.partial(study_row, "swarm_study_reuse_layer", task, variant))
      for task in SWARM_TASKS
      for variant in ("ppo", "lean_reuse_layer", "lean_while_below_layer", "reuse_no_search")),
    ("swarm_study_reuse_layer: the search against the control", "docs/results.md",
     functools.partial(search_versus_control, "swarm_study_reuse_layer")),
    ("swarm_study_reuse_layer: lean_reuse's phase cost in both units", "docs/results.md", reuse_units_cost),
    ("swarm_study_reuse_layer: the pendulum's lean_while_below_layer at B", "docs/results.md",
     functools.partial(seeds_at_b, "swarm_study_reuse_layer", "inverted_pendulum", "lean_while_below_layer")),
    *((f"fig5: the table's {run} row", "docs/results.md", functools.partial(figure_row, fig5, run, 475, False))
      for run in ("ppo", "ahpso_ppo", "ahpso_ppo:pso", "ahpso_ppo:no_critic", "ahpso_ppo:verified", "ppo:same_steps",
                  "ddpg")),
    *((f"fig6: the table's {run} row", "docs/results.md", functools.partial(figure_row, fig6, run, 450, True))
      for run in ("ppo", "ahpso_ppo", "ppo:same_steps", "ddpg")),
    ("fig5: fewer PPO iterations to stay at 475", "docs/results.md", lambda: (
        f"fewer PPO iterations to stay at 475: "
        f"{vs_ppo(fig5, 'iterations_stay20_475', fewer=True)}")),
    ("fig5: fewer PPO iterations to stay at 400", "docs/results.md", lambda: (
        f"to stay at 400: "
        f"{vs_ppo(fig5, 'iterations_stay20_400', fewer=True)}")),
    ("fig5: the evaluation return per PPO iteration", "docs/results.md", lambda: (
        f"(P = {vs_ppo(fig5, 'mean_eval_return')})")),
    ("fig6: first touch of 450", "docs/results.md", lambda: (
        f"first touches 450 sooner on most seeds (P = "
        f"{vs_ppo(fig6, 'iterations_first_450', fewer=True)})")),
    ("the paper's claims: first touch of 450", "docs/results.md", lambda: (
        f"touches 450 on the pendulum sooner (P = "
        f"{vs_ppo(fig6, 'iterations_first_450', fewer=True)})")),
    ("the paper's claims: holding 450", "docs/results.md", lambda: (
        f"on the pendulum AHPSO-PPO holds it sooner (P(AHPSO-PPO fewer) = "
        f"{vs_ppo(fig6, 'iterations_stay20_450', fewer=True)})")),
    ("fig6: holding 450 for 20", "docs/results.md", lambda: (
        f"stays there for 20: P = "
        f"{vs_ppo(fig6, 'iterations_stay20_450', fewer=True)}")),
    ("README: the real-step cost to hold the threshold", "README.md", lambda: (
        f"~{ratio(fig6()['ahpso_ppo']['env_steps_stay20_450'], fig6()['ppo']['env_steps_stay20_450'])}x PPO's "
        f"steps to hold the threshold on the pendulum "
        f"(~{ratio(fig5()['ahpso_ppo']['env_steps_stay20_475'], fig5()['ppo']['env_steps_stay20_475'])}x on cartpole")),
    ("fig6: behind PPO given the same steps at 150k", "docs/results.md", lambda: (
        "(P = {0}: a training return of {1} against {2})".format(*vs_same_steps(fig6, 150_000)))),
    ("fig6: the hybrid's real steps per seed", "docs/results.md", lambda: (
        f"AHPSO-PPO spends {np.mean(fig6()['ahpso_ppo']['env_steps_total']):,.0f} real env steps a seed")),
    ("fig6: behind PPO given the same steps at 50k", "docs/results.md", lambda: (
        "behind at 50k ({1} against {2}, P = {0})".format(*vs_same_steps(fig6, 50_000)))),
    ("confirm: Pendulum-v1's evaluation at B, lean", "docs/results.md", lambda: (
        f"**{versus_ppo('swarm_study_confirm', 'gymnax/Pendulum-v1', 'lean', 'eval_at_B')} +**")),
    ("confirm: cartpole at B/4, the control", "docs/results.md", lambda: (
        f"**{versus_ppo('swarm_study_confirm', 'cartpole', 'reuse_no_search', 'return_at_0.25B')} +**")),
    ("exact stop: the pendulum's defaults at B", "docs/results.md", lambda: (
        f"| 500 [478, 500] | {versus_ppo('swarm_study_exact_stop', 'inverted_pendulum', 'ahpso', 'return_at_1.0B')} |")),
    ("exact stop: cartpole's defaults per second", "docs/results.md", lambda: (
        f"**{versus_ppo('swarm_study_exact_stop', 'cartpole', 'ahpso', 'return_at_ppo_seconds')} -**")),
    ("exact stop confirmed: lean on cartpole", "docs/results.md", lambda: "".join(
        f"**{versus_ppo('swarm_study_exact_stop_confirm', 'cartpole', 'lean', f'return_at_{b}B')} {m}**"
        + rest for b, m, rest in (("0.25", "+", " | 158 | "), ("0.5", "-", " | 363 [266, 444] | "),
                                  ("1.0", "-", "")))),
    ("fig5: neither holds cartpole", "docs/results.md", lambda: (
        f"475: {share(fig5, 'ahpso_ppo', 'share_below_after_solve')} against PPO's "
        f"{share(fig5, 'ppo', 'share_below_after_solve')}; paired P = "
        f"{vs_ppo(fig5, 'share_below_after_solve', fewer=True)}), and the greedy policy on "
        f"{int(fig5()['ahpso_ppo']['fell_after_solve_greedy'].sum())} of 16 against PPO's "
        f"{int(fig5()['ppo']['fell_after_solve_greedy'].sum())}")),
    ("trap_adoption: the phase finds the flag", "docs/results.md", lambda: (
        f"returns ~99 on its fitness episode on {adoption_found('fresh')} seeds of the first variant")),
    ("trap_adoption: kept with PPO's steps off", "docs/results.md", lambda: (
        "(final evaluations " + " and ".join(
            f"{float(r['final_eval_return']):.0f}" for r in adoption_rows("fresh_preserve_no_ppo_steps")
            if found_the_flag(r)) + ")")),
    ("robustness: cartpole's row", "docs/results.md", lambda: robustness_row("cartpole", "fig5_cartpole")),
    ("robustness: the pendulum's row", "docs/results.md", lambda: robustness_row("pendulum", "fig6_inverted_pendulum")),
    ("fig5: behind PPO given the same steps at 500k", "docs/results.md", lambda: (
        "({1} against {2}, P = {0})".format(*vs_same_steps(fig5, 500_000)))),
    ("README: the default hybrid after solving", "README.md", lambda: (
        f"falls below 450 again on {fell('ahpso_ppo')} seeds (PPO: {fell('ppo').split()[0]}; with the steps in "
        f"parameter units {fell('ahpso_ppo:absolute').split()[0]})")),
    ("stability: ppo", "docs/results.md", lambda: "| ppo | " + stability_row("ppo")),
    ("stability: the default hybrid", "docs/results.md", lambda: (
        "| ahpso_ppo (the default: layer units) | " + stability_row("ahpso_ppo"))),
    ("stability: parameter units", "docs/results.md", lambda: (
        "| ahpso_ppo:absolute (parameter units) | "
        + stability_row("ahpso_ppo:absolute").replace(fell("ahpso_ppo:absolute"), f"**{fell('ahpso_ppo:absolute')}**", 1))),
    ("stability: the default's first solve", "docs/results.md", functools.partial(first_solves, "ahpso_ppo")),
    ("stability: no critic", "docs/results.md", lambda: "| ahpso_ppo:no_critic | " + stability_row("ahpso_ppo:no_critic")),
    ("stability: verified", "docs/results.md", lambda: "| ahpso_ppo:verified | " + stability_row("ahpso_ppo:verified")),
    ("stability: the falls are early", "docs/results.md", functools.partial(first_solves, "ahpso_ppo:absolute")),
    *((f"stability: {study}'s {run}", "docs/results.md",
       functools.partial(lambda run, study: f"| {run} | " + stability_row(run, study), run, study))
      for study, runs in {**STABILITY_CANDIDATES, **STABILITY_ROUND4}.items() for run in runs),
    ("stability: the first three rounds' best", "docs/results.md", lambda: "at best {} of 16 seeds still fall, against "
     "PPO's {}".format(min(int(fell(run, study).split()[0]) for study, runs in STABILITY_CANDIDATES.items()
                           for run in runs), fell("ppo").split()[0])),
    *((f"stability: {STABILITY_CONFIRM[0]}'s {run}", "docs/results.md",
       functools.partial(lambda run: f"| {run} | " + stability_row(run, STABILITY_CONFIRM[0]), run))
      for run in ("ppo", *STABILITY_CONFIRM[1])),
    *((f"stability: {study}'s first solves", "docs/results.md", functools.partial(lambda study, runs: (
        "first reaches 500 at PPO iteration " + ", ".join(f"{first_solve(r, study):g} ({r})" for r in runs)),
        study, runs)) for study, runs in (("stability_candidates4", ("ppo", *STABILITY_ROUND4["stability_candidates4"])),
                                          ("stability_candidates4_size", STABILITY_ROUND4["stability_candidates4_size"]),
                                          (STABILITY_CONFIRM[0], ("ppo", *STABILITY_CONFIRM[1])),
                                          (STABILITY_CARTPOLE, ("ppo", "ahpso_ppo", "ahpso_ppo:layer")))),
    *((f"stability: {STABILITY_CARTPOLE}'s {run}", "docs/results.md",
       functools.partial(lambda run: f"| {run} | " + stability_row(run, STABILITY_CARTPOLE), run))
      for run in ("ppo", "ahpso_ppo", "ahpso_ppo:layer")),
    ("stability: from iteration 60 on", "docs/results.md", functools.partial(late_falls, "ahpso_ppo:absolute")),
    ("stability: the greedy policy holds", "docs/results.md", greedy_holds),
    ("trap: Rejax's setting", "docs/results.md", lambda: "MountainCarContinuous-v0 | " + trap_row("mcc_rejax")),
    ("trap: gymnax-blines' setting", "docs/results.md", lambda: (
        "1M steps | MountainCarContinuous-v0 | " + trap_row("mcc_gymnax_blines"))),
    ("trap: RL Zoo's MountainCar-v0", "docs/results.md", lambda: "MountainCar-v0 | " + trap_row("mc_sb3_zoo")),
    ("trap: PPO found the flag and left it", "docs/results.md", trap_found_the_flag),
    ("trap: no evaluation at the flag", "docs/results.md", trap_never_evaluated_at_the_flag),
    *((f"trap study: {v}", "docs/results.md", functools.partial(lambda v: f"| {v} | " + trap_study_row(v), v))
      for v in ("ppo", "ppo_norm", "ppo_wide", "explore", "no_search", "explore_3", "explore_40")),
    ("trap study confirmed: explore_40", "docs/results.md", lambda: (
        "| explore_40, seeds 16-31 | " + trap_study_row("explore_40", "trap_study_confirm"))),
    ("trap study: search against no search", "docs/results.md", lambda: (
        f"explore_40 against no_search {trap_search_vs_no_search('explore_40')} on seeds 0-15 and "
        f"{trap_search_vs_no_search('explore_40', 'trap_study_confirm')} on seeds 16-31")),
    ("trap study: the first phase found the flag", "docs/results.md", lambda: (
        f"first phase's gbest reaches the flag on {phase_found('explore')} seeds with 20 swarm iterations and "
        f"{phase_found('explore_40')} with 40 ({phase_found('explore_40', 'trap_study_confirm')} on seeds 16-31)")),
    ("trap_adoption_hold: the critic first keeps the flag", "docs/results.md", hold_kept),
    *((f"trap study, stuck and alone: {v}", "docs/results.md",
       functools.partial(lambda v: f"| {v} | " + trap_study_row(v, "trap_study_stuck"), v))
      for v in ("explore_stuck", "swarm_alone")),
    *((f"trap study, per-layer scales: {v}", "docs/results.md",
       functools.partial(lambda v: f"| {v} | " + trap_study_row(v, "trap_study_layer"), v))
      for v in ("explore_layer", "explore_layer_1")),
    ("trap study: how far the found actor is", "docs/results.md", layer_scale_move),
    *((f"trap: DeepSea size {n}", "docs/results.md", functools.partial(lambda n: (
        f"size {n}, 1M steps | DeepSea-bsuite | " + trap_row(f"deepsea{n}_gymnax_blines", "trap_ppo_deepsea")), n))
      for n in (8, 10, 12)),
    *((f"trap study, DeepSea: {v}", "docs/results.md",
       functools.partial(lambda v, st: f"| {v} | " + trap_study_row(v, st), v, st))
      for st, vs in (("trap_study_deepsea", ("ppo", "ppo_entropy", "explore", "no_search", "explore_return",
                                              "explore_unsharpened")),
                     ("trap_study_deepsea_gain", ("explore_adopt10", "explore_adopt100"))) for v in vs),
    ("trap study, DeepSea: the phase finds the treasure", "docs/results.md", deepsea_found),
    *((f"trap study, DeepSea confirmed: {v}", "docs/results.md",
       functools.partial(lambda v: f"| {v}, seeds 16-31 | " + trap_study_row(v, "trap_study_deepsea_confirm"), v))
      for v in ("ppo", "explore", "no_search")),
    ("trap study, DeepSea confirmed: found and held", "docs/results.md", lambda: (
        "explore against no_search: P = {}. The phase finds the treasure on {} of 16, and {} of 16 end at it (PPO's "
        "{} solved seeds end going left)".format(
            paired(trap_study("trap_study_deepsea_confirm")["explore"]["solved"],
                   trap_study("trap_study_deepsea_confirm")["no_search"]["solved"]),
            int((trap_study("trap_study_deepsea_confirm")["explore"]["phase_gbest_return"] >= 1.9).sum()),
            int(at_treasure(trap_study("trap_study_deepsea_confirm")["explore"]).sum()),
            int((trap_study("trap_study_deepsea_confirm")["ppo"]["solved"]
                 * ~at_treasure(trap_study("trap_study_deepsea_confirm")["ppo"])).sum())))),
    *((f"trap study, MountainCar-v0: {v}", "docs/results.md",
       functools.partial(lambda v: f"| {v} | " + mc_row(v), v))
      for v in ("ppo", "explore", "no_search", "explore_unsharpened")),
    ("trap study, MountainCar-v0: the phase finds the flag", "docs/results.md", mc_found),
    ("trap study, MountainCar-v0: not faster", "docs/results.md", mc_versus),
    ("trap study, MountainCar-v0: PPO finds the flag itself", "docs/results.md", mc_ppo_first_flag),
    ("trap study, MountainCar-v0: preserving the function", "docs/results.md", mc_preserve),
    ("trap study, MountainCar-v0: how far the found actor is", "docs/results.md", lambda: (
        "the adopted actor's move, {:.1f} [{:.1f}, {:.1f}] layer".format(
            *stats.iqm_ci(trap_study("trap_study_mc")["explore"]["phase_gbest_move"])))),
    ("trap study, DeepSea: it does not hold", "docs/results.md", deepsea_holds),
    ("trap study, DeepSea: PPO falls too", "docs/results.md", deepsea_ppo_falls),
    *((f"trap study, DeepSea hold: {v}", "docs/results.md",
       functools.partial(lambda v: f"| {v} | " + trap_study_row(v, "trap_study_deepsea_hold"), v))
      for v in ("explore_lr1e-4", "explore_ent05")),
    ("trap study, DeepSea hold: who ends at the treasure", "docs/results.md", deepsea_hold_study),
    *((f"trap study, DeepSea hold confirmed: {v}", "docs/results.md",
       functools.partial(lambda v: f"| {v}, seeds 16-31 | " + trap_study_row(v, "trap_study_deepsea_hold_confirm"), v))
      for v in ("explore_lr1e-4", "explore_ent05")),
    ("trap study, DeepSea hold confirmed: who ends at the treasure", "docs/results.md", deepsea_hold_confirmed),
    ("trap study: the search alone", "docs/results.md", search_alone),
    ("trap study: waiting until PPO is stuck", "docs/results.md", stuck_costs),
    ("trap study: when the stuck detector fires", "docs/results.md", stuck_phases),
    ("trap study: a detector quiet once solved", "docs/results.md", stuck_quiet),
    *((f"trap study on the five tasks: {task}", "docs/results.md", functools.partial(lambda task, n: (
        f"| {task} ({n}) | " + " | ".join(versus_ppo("swarm_study_explore", task, "explore", f"return_at_{b}B")
                                        for b in ("0.25", "0.5", "1.0")) + " |"), task, n))
      for task, n in (("cartpole", 292), ("inverted_pendulum", 146), ("gymnax/Pendulum-v1", 100),
                      ("gymnax/Acrobot-v1", 200))),
    ("trap study on the five tasks: Acrobot-v1's phase", "docs/results.md", lambda: (
        f"phase alone takes {phase_steps('swarm_study_explore', 'gymnax/Acrobot-v1', 'explore')} real env steps "
        "of B = 100,000")),
    ("trap study on the five tasks: Pendulum-v1's phase", "docs/results.md", lambda: (
        f"the phase takes {phase_steps('swarm_study_explore', 'gymnax/Pendulum-v1', 'explore')} of B = 1M")),
    ("README: MountainCar-v0's flag found, no sooner", "README.md", mc_readme),
    ("README: DeepSea held with a smaller learning rate", "README.md", deepsea_lr_readme),
    ("README: the swarm escapes the trap", "README.md", lambda: "solves MountainCarContinuous-v0 on {} seeds and on {} "
     "fresh ones".format(*(f"{int(trap_study(st)['explore_40']['solved'].sum())} of 16"
                           for st in ("trap_study", "trap_study_confirm")))),
    ("README: ours against the faster peer", "README.md", lambda: "ours trains it {:.2f}x faster than the faster, {}".format(
        *min((v["train_s"] / peers()["ours"]["train_s"], k.split(",")[0]) for k, v in peers().items() if k != "ours"))),
    ("bench_peers: ours against the faster peer", "docs/performance.md", lambda: (
        "Ours is ahead of both on the same work, by {:.2f}x to {:.2f}x".format(*(lambda r: (min(r), max(r)))(
            [v["train_s"] / peers()["ours"]["train_s"] for k, v in peers().items() if k != "ours"])))),
    ("bench_peers --split: where the gap is", "docs/performance.md", peer_split),
    ("bench_peers --ops: launches per iteration", "docs/performance.md", peer_ops),
    ("bench_swarm: the lowest medians", "docs/ahpso.md", lowest_counts),
    ("bench_swarm: 30-D sphere, bounded", "docs/ahpso.md", lambda: (
        f"30-D sphere, bounded: {swarm_bench()['bounded', 'sphere', 30, 'ahpso']:,.0f} against "
        f"{swarm_bench()['bounded', 'sphere', 30, 'pso']:.1e}; 30-D Rastrigin: "
        f"{swarm_bench()['bounded', 'rastrigin', 30, 'ahpso']:.0f} against "
        f"{swarm_bench()['bounded', 'rastrigin', 30, 'pso']:.0f})")),
    ("bench_swarm: the two changes", "docs/ahpso.md", lambda: (
        f"(30-D sphere {swarm_bench()['bounded', 'sphere', 30, 'ahpso_fixed']:.1f}, Griewank "
        f"{swarm_bench()['bounded', 'griewank', 30, 'ahpso_fixed']:.2f} against "
        f"{swarm_bench()['bounded', 'griewank', 30, 'ahpso']:.1f})")),
    ("bench_swarm: 100-D Ackley", "docs/ahpso.md", lambda: (
        f"(100-D Ackley, bounded: {swarm_bench()['bounded', 'ackley', 100, 'ahpso_fixed']:.1f} against PSO's "
        f"{swarm_bench()['bounded', 'ackley', 100, 'pso']:.1f})")),
    ("README: the trap", "README.md", trap_in_the_readme),
    ("README: DeepSea", "README.md", lambda: (
        "DeepSea of size 12 (PPO's best published setting solves {} of 16 seeds),".format(
            int(trap("trap_ppo_deepsea")["deepsea12_gymnax_blines"]["solved"].sum()))
        + " one phase whose fitness also sees the furthest column reached (`swarm.progress_weight=1`), its found "
        "actor's logits sharpened for PPO (`swarm.adopt_gain=30`), solves {} of 16 seeds, P = {} against PPO and "
        "separated from the no-search control ({} of 16 on fresh seeds), but only {} of 16 still hold the treasure at "
        "the end".format(
            int(trap_study("trap_study_deepsea")["explore"]["solved"].sum()),
            paired(trap_study("trap_study_deepsea")["explore"]["solved"], trap_study("trap_study_deepsea")["ppo"]["solved"]),
            int(trap_study("trap_study_deepsea_confirm")["explore"]["solved"].sum()),
            int(at_treasure(trap_study("trap_study_deepsea")["explore"]).sum())))),
    ("population: the swarm keeps moving", "docs/results.md", lambda: (
        f"by a median of {lr_moves('cartpole', 'ahpso')} decades a step under the swarm")),
    ("population: PBT's rule moves less", "docs/results.md", lambda: (
        f"a median of {lr_moves('cartpole', 'pbt')} decades under PBT's rule")),
    ("population at B/4: MountainCarContinuous-v0 stays a trap", "docs/results.md", lambda: (
        "every outcome is a return within {} of 0".format(
            next(d for d in (0.01, 0.1, 1.0, 100.0) if np.abs(np.concatenate(list(population_study(
                "population_study_quarter_more")["gymnax/MountainCarContinuous-v0"].values()))).max() < d)))),
    ("population at B/4: the pendulum's learning rates", "docs/results.md", lambda: (
        "whose median learning rate is "
        f"{lr_median('population_study_quarter', 'inverted_pendulum', 'ahpso', last=False)}, where the task's "
        "tuned one is 3e-3, the top of the `lr` box. Both moving rules raise it (the median over members and seeds "
        f"at the last step: {lr_median('population_study_quarter', 'inverted_pendulum', 'ahpso', last=True)} under "
        f"the swarm's, {lr_median('population_study_quarter', 'inverted_pendulum', 'pbt', last=True)} under PBT's)")),
]


def test_the_candidate_studies_reran_ppo_to_the_same_numbers():
    """The candidate rounds (later commits, the same seeds and configs, an AVX2 CPU) give the main
    study's (an AVX-512 CPU) PPO per-seed numbers, bit for bit: PPO's pendulum runs are the same on
    both. The hybrid's are not (results.md)."""
    assert device("stability_candidates") != device(), "the claim is about two kinds of CPU"
    for study in ("stability_candidates", "stability_candidates2", "stability_candidates3", "stability_candidates4",
                  "stability_candidates4_size"):
        rerun = stability(study)["ppo"]
        for key in rerun:  # the first rounds' files have no first_solve column
            np.testing.assert_array_equal(rerun[key], stability()["ppo"][key], err_msg=f"{study} ppo {key}")


def test_verified_acceptance_changed_no_seeds_curve():
    """results.md: under `verified` every seed's curve is the parameter-unit hybrid's, bit for bit."""
    c = stability_curves()
    np.testing.assert_array_equal(c["ahpso_ppo:verified"], c["ahpso_ppo:absolute"])


@pytest.mark.parametrize("name,path,expected", CLAIMS, ids=[c[0] for c in CLAIMS])
def test_the_doc_says_what_the_committed_data_shows(name, path, expected):
    text = expected()
    assert " ".join(text.split()) in doc(path), f"{path} should say: {text}"


POPULATION_STUDIES = ("population_study", "population_study_confirm", "population_study_quarter",
                      "population_study_quarter_confirm", "population_study_quarter_more")


@functools.cache
def population_study(study: str = "population_study") -> dict:
    """{task: {method: outcome per population seed}} of experiments/results/<study>."""
    _, rows = read_csv(RESULTS / study / "per_seed.csv")
    out: dict = {}
    for r in rows:
        out.setdefault(r["task"], {}).setdefault(r["method"], []).append(float(r["outcome"]))
    return {task: {m: np.array(v) for m, v in by.items()} for task, by in out.items()}


def population_row(task: str, method: str, study: str = "population_study") -> str:
    """One row of a population study's table as docs/results.md writes it (table.md's format)."""
    scores = population_study(study)[task]
    x = scores[method]
    cells = ["" if other == method else paired(x, scores[other]) for other in ("random", "pbt", "ppo")]
    iqm, lo, hi = stats.iqm_ci(x)
    return f"| {iqm:.1f} [{lo:.1f}, {hi:.1f}] | " + " | ".join(cells) + " |"


@functools.cache
def trajectories(study: str) -> list[dict]:
    """The rows of a population study's trajectories.csv.gz (one per member, seed and step)."""
    return read_csv(RESULTS / study / "trajectories.csv.gz")[1]


def lr_moves(task: str, method: str) -> str:
    """The median change of a member's log10 learning rate from one population step to the next,
    over every member and seed of the screen's trajectories, as results.md quotes it."""
    lr = {(int(r["seed"]), int(r["member"]), int(r["iteration"])): float(r["lr"]) for r in trajectories("population_study")
          if r["task"] == task and r["method"] == method}
    steps = sorted({k[2] for k in lr})
    following = dict(zip(steps[:-1], steps[1:]))
    moves = [abs(np.log10(lr[s, j, following[i]] / x)) for (s, j, i), x in lr.items() if i in following]
    return f"{np.median(moves):.2f}"


def lr_median(study: str, task: str, method: str, last: bool) -> str:
    """The median learning rate over every member and seed of a population study's trajectories,
    at its first population step or its last, as results.md quotes it."""
    rows = [r for r in trajectories(study) if r["task"] == task and r["method"] == method]
    step = (max if last else min)(int(r["iteration"]) for r in rows)
    return f"{np.median([float(r['lr']) for r in rows if int(r['iteration']) == step]):.1e}"


@pytest.mark.parametrize("study", POPULATION_STUDIES)
def test_the_population_tables_are_the_committed_data(study):
    """Every row of docs/results.md's population tables (the screen's, the confirmation's),
    recomputed from their per_seed.csv."""
    text = doc("docs/results.md")
    for task, by_method in population_study(study).items():
        for method in by_method:
            label = "ppo (N seeds, the best by training return)" if method == "ppo" else f"pbt_ppo {method}"
            row = " ".join(f"| {task} | {label} {population_row(task, method, study)}".split())
            assert row in text, f"docs/results.md should have the row of {study}: {row}"


STAMPED = ("commit", "command", "jax", "device", "date")


def stamp_of(path: Path):
    """A results file's stamp: the first line of a Markdown or CSV file, a key of a JSON file, the
    text chunk of a PNG."""
    if path.suffix == ".md":
        first = path.read_text().splitlines()[0]
        return first if first.startswith("> stamp: ") else None
    if path.name.endswith((".csv", ".csv.gz")):
        return read_csv_stamp(path)
    if path.suffix == ".json":
        return json.loads(path.read_text()).get("stamp")
    if path.suffix == ".png":
        from PIL import Image

        return Image.open(path).info.get("Description")
    raise AssertionError(f"{path}: no stamp format for this kind of file")


def results_files() -> list[Path]:
    """Every file under experiments/results/ but a study's working `runs/` folder (removed when it ends)."""
    return [p for p in sorted(RESULTS.rglob("*")) if p.is_file() and "runs" not in p.relative_to(RESULTS).parts]


def test_every_results_file_carries_its_stamp():
    stamps = {p: stamp_of(p) for p in results_files()}
    unstamped = [str(p.relative_to(RESULTS)) for p, s in stamps.items() if not s]
    assert not unstamped, f"results files without a stamp: {unstamped}"
    for p, s in stamps.items():
        if isinstance(s, dict):
            assert all(s.get(k) for k in STAMPED), f"{p}: the stamp lacks one of {STAMPED}: {s}"


def test_a_stamps_cpu_names_the_instruction_set_xla_uses(monkeypatch):
    """`--xla_cpu_max_isa=AVX2` on an AVX-512 CPU computes an AVX2 machine's numbers bit for bit (a
    16-seed pendulum study's curves, checked), so its stamp says AVX2 and its margins file is avx2's."""
    from common import cpu, isa_tag

    monkeypatch.delenv("XLA_FLAGS", raising=False)
    own = cpu()
    monkeypatch.setenv("XLA_FLAGS", "--xla_force_host_platform_device_count=2 --xla_cpu_max_isa=AVX2")
    assert cpu().startswith(own.partition(" (")[0] + " (AVX2")
    assert isa_tag(f"cpu: {cpu()}") == "avx2"
    assert isa_tag("cpu: AMD EPYC (AVX-512)") == "avx512" and isa_tag("cpu: AMD EPYC (AVX2)") == "avx2"
    monkeypatch.setenv("XLA_FLAGS", "--xla_cpu_max_isa=AVX512_VNNI")
    assert isa_tag(f"cpu: {cpu()}") == "avx512"
