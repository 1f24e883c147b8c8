#!/usr/bin/env bash
# The main job on the bundled example: examples/hello.wav -> out/hello.json + out/hello.csv (the
# curves) and out/hello.blend (the demo JALI face with the generated, editable keys), headless.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
mkdir -p out
.venv/bin/visemenet infer examples/hello.wav -o out/hello.json
.venv/bin/visemenet infer examples/hello.wav -o out/hello.csv --format csv
.venv/bin/python - <<'PY'
import os, sys
import bpy
sys.path.insert(0, os.getcwd())
from blender_addon import demo_face
bpy.ops.wm.read_homefile(use_empty=True)
demo_face.build(bpy.context.scene)
bpy.ops.wm.save_as_mainfile(filepath=os.path.abspath("out/demo_face.blend"))
os._exit(0)
PY
.venv/bin/python -m blender_addon.cli --blend out/demo_face.blend --object Face --audio examples/hello.wav \
    --template auto -o out/hello.blend
echo "wrote out/hello.json, out/hello.csv (curves) and out/hello.blend (keys on the demo face)"
