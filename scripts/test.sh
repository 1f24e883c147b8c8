#!/usr/bin/env bash
# The test command (README and CI): install, then the core tests, then the tests in the bpy module
# (a separate pytest process: the bpy module keeps global state and must end with os._exit).
set -uo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh || exit 1
.venv/bin/python -m pytest -q tests --ignore=tests/blender "$@"
rc=$?
if [ -d tests/blender ]; then
  .venv/bin/python -m pytest -q -p no:cacheprovider tests/blender "$@"
  rc2=$?
  [ $rc -eq 0 ] && rc=$rc2
fi
# pytest's exit 5 (no tests collected) is a failure here
exit $rc
