"""Where the test suite's compile time goes: every XLA compile of every process, with its test.

    python experiments/lab/suite_compiles.py                    # the whole suite, ~20 min on 2 cores
    python experiments/lab/suite_compiles.py tests/test_cli.py  # any pytest arguments instead

Runs `pytest -n 2 --dist loadgroup` (scripts/test.sh's setting) with a `sitecustomize` on
PYTHONPATH that wraps JAX's `compile_or_get_cached` in every Python process the suite starts
(workers, CLI subprocesses, notebook kernels). Each compile is recorded with its test (pytest's
`PYTEST_CURRENT_TEST`, which subprocesses inherit), the program's name, a hash of its module text
and its seconds (a persistent-cache hit counts as its load time). Prints the totals, the programs
by name, the tests by compile seconds and what was compiled again from the same module text, and
saves experiments/results/suite_compiles.md.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # experiments/: common.py
from common import RESULTS, stamp, write_md  # noqa: E402

import collections
import json
import os
import subprocess
import tempfile

ROOT = Path(__file__).resolve().parents[2]
HOOK = '''
import atexit, hashlib, json, os, time
_records = []
try:
    from jax._src import compiler
    _compile = compiler.compile_or_get_cached
    def _recorded(backend, computation, *args, **kwargs):
        text = computation.operation.get_asm(large_elements_limit=20, enable_debug_info=False)
        t = time.perf_counter()
        out = _compile(backend, computation, *args, **kwargs)
        _records.append([os.environ.get("PYTEST_CURRENT_TEST", "").split(" (")[0],
                         str(computation.operation.attributes["sym_name"]).strip('"'),
                         hashlib.sha1(text.encode()).hexdigest()[:12], time.perf_counter() - t])
        return out
    compiler.compile_or_get_cached = _recorded
except Exception as err:
    print("suite_compiles: no hook:", err)
@atexit.register
def _dump():
    with open(os.environ["SUITE_COMPILES_LOG"], "a") as f:
        f.writelines(json.dumps(r) + "\\n" for r in _records)
'''


def main() -> None:
    st = stamp()
    pytest_args = sys.argv[1:]
    with tempfile.TemporaryDirectory() as hook_dir:
        (Path(hook_dir) / "sitecustomize.py").write_text(HOOK)
        log = Path(hook_dir) / "compiles.jsonl"
        env = {**os.environ, "PYTHONPATH": hook_dir, "SUITE_COMPILES_LOG": str(log)}
        run = subprocess.run([sys.executable, "-m", "pytest", "-q", "-n", "2", "--dist", "loadgroup",
                              "-p", "no:cacheprovider", *pytest_args], cwd=ROOT, env=env)
        records = [json.loads(line) for line in log.read_text().splitlines()] if log.exists() else []
    seconds = [r[3] for r in records]
    big = [r for r in records if r[3] > 1.0]
    by_name, by_test, by_hash = collections.Counter(), collections.Counter(), collections.defaultdict(list)
    for test, name, digest, s in records:
        by_name[name] += s
        by_test[test or "(outside a test)"] += s
        by_hash[digest].append(s)
    again = sum(sum(v) - max(v) for v in by_hash.values() if len(v) > 1)
    command = " ".join(["python experiments/lab/suite_compiles.py", *pytest_args])
    lines = [f"`{command}` (pytest exit {run.returncode}).", "",
             f"- {len(records):,} compiles, {sum(seconds):,.0f} s; {len(big)} over 1 s hold "
             f"{sum(r[3] for r in big):,.0f} s",
             f"- compiled again from the same module text: {again:,.0f} s", "",
             "| program | compiles | s |", "|---|---|---|"]
    lines += [f"| {n} | {sum(1 for r in records if r[1] == n)} | {s:.1f} |" for n, s in by_name.most_common(12)]
    lines += ["", "| test | compile s |", "|---|---|"]
    lines += [f"| {t} | {s:.1f} |" for t, s in by_test.most_common(25)]
    write_md(RESULTS / "suite_compiles.md", "\n".join(lines), st)


if __name__ == "__main__":
    main()
