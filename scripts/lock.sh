#!/usr/bin/env bash
# Rewrite requirements/constraints.txt from a fresh environment: every package setup.sh installs, at the
# versions pip resolves today (the lock that setup.sh then installs from, so that two clones months apart
# get the same numpy). Run after changing pyproject.toml's dependencies, and commit the result.
set -euo pipefail
cd "$(dirname "$0")/.."
PYTHON="${PYTHON:-python3.11}"
command -v "$PYTHON" >/dev/null 2>&1 || PYTHON=python3
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT
"$PYTHON" -m venv "$tmp/venv"
"$tmp/venv/bin/python" -m pip install -q --upgrade pip
"$tmp/venv/bin/python" -m pip install -q "torch==2.13.0"
"$tmp/venv/bin/python" -m pip install -q -e ".[test,tensorboard]"
{
  echo "# Every package of the environment, transitive ones included, at the version setup installs (pip -c)."
  echo "# Regenerate after changing pyproject.toml's dependencies: scripts/lock.sh (then commit it)."
  "$tmp/venv/bin/python" -m pip --version | awk '{print "pip==" $2}'
  "$tmp/venv/bin/python" -m pip freeze --all 2>/dev/null | grep -i '^setuptools=='
  "$tmp/venv/bin/python" -m pip freeze 2>/dev/null | grep -v '^#\|^-e\|^wldm' | sed 's/^torch==\([0-9.]*\)+cpu$/torch==\1/'
} > requirements/constraints.txt.new
mv requirements/constraints.txt.new requirements/constraints.txt
echo "wrote requirements/constraints.txt ($(grep -vc '^#' requirements/constraints.txt) packages)"
