"""experiments/reproduce.py --quick: every file of a figure is produced from a real (tiny) run."""

import csv
import subprocess
import sys

from conftest import ROOT


def test_quick_fig5_writes_figure_table_and_per_seed_csvs(tmp_path):
    out = tmp_path / "fig5"
    result = subprocess.run([sys.executable, "reproduce.py", "--figure", "fig5", "--quick", "--out", str(out)],
                            cwd=ROOT / "experiments", capture_output=True, text=True, timeout=400)
    assert result.returncode == 0, result.stderr[-3000:]
    assert sorted(p.name for p in out.iterdir()) == ["curves.csv", "figure.png", "per_seed.csv", "table.md",
                                                     "timing.json"]
    table = (out / "table.md").read_text()
    for algo in ("ppo", "ahpso_ppo", "ddpg"):
        assert f"| {algo} |" in table
    assert "Probability that an AHPSO-PPO seed beats a PPO seed" in table
    rows = list(csv.DictReader(open(out / "per_seed.csv")))
    assert [(r["algo"], r["seed"]) for r in rows] == [(a, s) for a in ("ppo", "ahpso_ppo", "ddpg") for s in "01"]
    assert all(0 < float(r["final_return"]) <= 50 for r in rows)  # max_episode_steps=50 in --quick
    curves = list(csv.DictReader(open(out / "curves.csv")))
    assert {r["algo"] for r in curves} == {"ppo", "ahpso_ppo", "ddpg"}
    hybrid = [r for r in curves if r["algo"] == "ahpso_ppo" and r["seed"] == "0"]
    ppo = [r for r in curves if r["algo"] == "ppo" and r["seed"] == "0"]
    assert int(hybrid[-1]["env_steps"]) > int(ppo[-1]["env_steps"])  # the swarm's real steps are counted
