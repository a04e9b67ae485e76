"""experiments/swarm_study.py's budget rule, without training: a hybrid run whose seeds end short of B
real env steps is trained again with the cycles its measured cost a cycle needs."""

import math
import sys

from conftest import ROOT

sys.path.insert(0, str(ROOT / "experiments"))
import swarm_study  # noqa: E402

TASK, DEFAULTS = "cartpole", ["algo=ahpso_ppo"]


def fake_runs(monkeypatch, real_per_cycle: int) -> list[int]:
    """Replace the training with runs whose seeds spend `real_per_cycle` real steps a cycle; returns
    the `total_timesteps` of every run asked for."""
    asked = []

    def train_or_reuse(task, overrides, seeds, extra, run_dir):
        total = int(overrides[-1].removeprefix("total_timesteps="))
        asked.append(total)
        cycles = total // per_cycle_ppo
        return {"env_steps_per_seed": [cycles * real_per_cycle, cycles * real_per_cycle + 7] * (seeds // 2)}, {}

    _, per_cycle_ppo, _ = swarm_study.hybrid_cycles(TASK, DEFAULTS, [])
    monkeypatch.setattr(swarm_study, "train_or_reuse", train_or_reuse)
    return asked


def test_a_run_short_of_b_is_trained_again_with_the_cycles_it_needs(monkeypatch, tmp_path):
    budget = swarm_study.ppo_budget(TASK, [])
    cycles, per_cycle_ppo, full = swarm_study.hybrid_cycles(TASK, DEFAULTS, [])
    assert cycles < full  # the defaults' upper bound caps the cycles on cartpole
    cost = per_cycle_ppo + 500  # phases far cheaper than the bound: the first run ends short of B
    assert cycles * cost < budget
    asked = fake_runs(monkeypatch, cost)
    summary, _, override = swarm_study.train_hybrid(TASK, DEFAULTS, 2, [], tmp_path)
    again = math.ceil(budget * cycles / (cycles * cost)) + 1
    assert asked == [cycles * per_cycle_ppo, again * per_cycle_ppo]
    assert override == [f"total_timesteps={again * per_cycle_ppo}"]
    assert min(summary["env_steps_per_seed"]) >= budget


def test_a_run_that_passes_b_or_has_bs_ppo_steps_is_not_trained_again(monkeypatch, tmp_path):
    cycles, per_cycle_ppo, full = swarm_study.hybrid_cycles(TASK, DEFAULTS, [])
    budget = swarm_study.ppo_budget(TASK, [])
    asked = fake_runs(monkeypatch, budget)  # one cycle passes B
    swarm_study.train_hybrid(TASK, DEFAULTS, 2, [], tmp_path)
    assert asked == [cycles * per_cycle_ppo]
    lean = swarm_study.overrides_for("lean", TASK)
    cycles, per_cycle_ppo, full = swarm_study.hybrid_cycles(TASK, lean, [])
    assert cycles == full  # a cheap swarm gets B's PPO steps: never more, even if it ends short
    asked = fake_runs(monkeypatch, 1)
    swarm_study.train_hybrid(TASK, lean, 2, [], tmp_path)
    assert asked == [full * per_cycle_ppo]
