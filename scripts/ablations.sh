#!/usr/bin/env bash
# The paper's ablations (section 6), each trained with the same reduced budget on the small corpus
# (`visemenet corpus build --out corpus/small --hours 0.5 --seed 3`), one thread each:
#   full (z,q,x + LSTM), audio-based (x), phoneme-based (z,x), landmark-based (q,x),
#   GRU-based, sliding-window (per-frame MLP, no memory).
# Results: runs/abl_*/eval.json, collected by scripts/results.py into docs/results.md.
set -uo pipefail
cd "$(dirname "$0")/.."
CORPUS=${CORPUS:-corpus/small}
COMMON="--corpus $CORPUS --pretrain-steps 400 --joint-steps 800 --hidden 128 --viseme-hidden 128 --fc 128 --threads 1"
run() { name=$1; shift; mkdir -p runs/abl_$name; .venv/bin/python -m visemenet_core train $COMMON --run runs/abl_$name "$@" > runs/abl_$name/stdout.log 2>&1; echo "$name done: $(tail -1 runs/abl_$name/stdout.log)"; }
run full
run audio --viseme-inputs x
run phoneme --viseme-inputs zx
run landmark --viseme-inputs qx
run gru --cell gru
run window --cell mlp
