#!/usr/bin/env bash
# The test command (README and CI): install, then the core tests, then the tests in the bpy module
# (a separate pytest process: the bpy module keeps global state and must end with os._exit).
#   bash scripts/test.sh [ARGS for the core run] [--blender ARGS for the Blender run]
# Each run gets only its own arguments (a -k filter meant for one would make the other collect
# nothing); a run without arguments runs all of its tests.
set -uo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh || exit 1
core=() blender=() side=core
for a in "$@"; do
  if [ "$a" = "--blender" ]; then side=blender; continue; fi
  if [ $side = core ]; then core+=("$a"); else blender+=("$a"); fi
done
.venv/bin/python -m pytest -q tests --ignore=tests/blender "${core[@]}"
rc=$?
if [ -d tests/blender ]; then
  .venv/bin/python -m pytest -q -p no:cacheprovider tests/blender "${blender[@]}"
  rc2=$?
  [ $rc -eq 0 ] && rc=$rc2
fi
# any nonzero pytest status fails, pytest's exit 5 (no tests collected) included
exit $rc
