#!/usr/bin/env bash
# Create .venv (Python 3.11 by default; 3.12 and 3.13 work too: PYTHON=python3.12) and install
# ahpso_jax with its pinned dependencies.
# Idempotent: reinstalls only when pyproject.toml changed. Sourced by train.sh and test.sh.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3.11}
command -v "$PY" >/dev/null 2>&1 || PY=python3
"$PY" -c 'import sys; assert (3, 11) <= sys.version_info[:2] <= (3, 13), "ahpso_jax needs Python 3.11-3.13, found " + sys.version' 
stamp=.venv/.installed-$(sha256sum pyproject.toml | cut -c1-16)
if [ ! -f "$stamp" ]; then
  [ -x .venv/bin/python ] || "$PY" -m venv .venv
  # -qq: errors only (pip warns about this machine's own index settings on every package)
  .venv/bin/python -m pip install -qq --upgrade pip
  # setuptools prints a notice about editable installs (a UserWarning in the build step): not ours to act on
  PYTHONWARNINGS="ignore::UserWarning" .venv/bin/python -m pip install -qq -e ".[test]"
  rm -f .venv/.installed-*
  touch "$stamp"
fi
