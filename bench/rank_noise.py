"""How much of a difference in the install guard's rank is noise: a paired bootstrap over the dev
utterances.

    .venv/bin/python bench/rank_noise.py NEW.json [--old OLD.json] [--labels corpus/realspeech
        --labels corpus/realspeech_debian2] [--draws 1000]

Both models run once on every realspeech_dev utterance with truth (training/cli.dev_counts, the
loop the guard's kit_scores pools: pipeline.animate, numpy engine, post-processing as shipped;
OLD defaults to the packaged model). For each of the guard's two truths (training/cli._real_rank: shape + lip closure
+ rest over the gold, forced-aligned utterances, and over the silver ones, the held-out Debian
voice) it prints the new model's rank difference, and, resampling the utterances with
replacement (the same draw for both models, so what they share cancels), the difference's
standard deviation and 90% interval. Round 31 set training/cli.REAL_MARGIN (0.001) from it: the
gold difference's sd was 0.0013 to 0.011 between the round's models, so a gold difference under
0.001 is not one the dev set can show.
"""
from __future__ import annotations

import argparse
import os
import sys
from typing import Dict, List

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from visemenet_core import model_io, mouth_measures as mm  # noqa: E402
from visemenet_core.training import cli as train_cli  # noqa: E402


def rank(counts: List[mm.MouthCounts]) -> float:
    """training/cli._real_rank of the pooled counts: shape + lip closure + rest."""
    total = mm.MouthCounts()
    for c in counts:
        total.add(c)
    return train_cli._real_rank({"all gold": total.scores()})


def paired_bootstrap(new: List[mm.MouthCounts], old: List[mm.MouthCounts], draws: int,
                     seed: int = 0) -> np.ndarray:
    """(draws,) rank(new) - rank(old) over utterance draws with replacement (one draw for both)."""
    rng = np.random.default_rng(seed)
    n = len(new)
    out = np.empty(draws)
    for k in range(draws):
        i = rng.integers(0, n, n)
        out[k] = rank([new[j] for j in i]) - rank([old[j] for j in i])
    return out


def by_truth(utterances) -> Dict[str, List[mm.MouthCounts]]:
    """training/cli.dev_counts' utterances -> {"gold": counts, "silver": counts}, in file order
    (gold: the line has a transcript alignment, `gold_phones`)."""
    out: Dict[str, List[mm.MouthCounts]] = {"gold": [], "silver": []}
    for u in utterances:
        out["gold" if u.line.get("gold_phones") else "silver"].append(u.counts)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("new", help="the candidate model file")
    ap.add_argument("--old", default=None, help="the model it is held against (default: packaged)")
    ap.add_argument("--labels", action="append", default=None,
                    help="label-real folders (default corpus/realspeech, corpus/realspeech_debian2)")
    ap.add_argument("--draws", type=int, default=1000)
    args = ap.parse_args(argv)
    old_model = args.old or model_io.default_path()
    dirs = args.labels or [os.path.join(ROOT, "corpus", n) for n in ("realspeech", "realspeech_debian2")]
    new, old = (by_truth(train_cli.dev_counts(m, dirs)) for m in (args.new, old_model))
    parts = {name: (new[name], old[name]) for name in ("gold", "silver")}
    for name, (new_c, old_c) in parts.items():
        if not new_c:
            print(f"{name}: no utterances")
            continue
        d = rank(new_c) - rank(old_c)
        b = paired_bootstrap(new_c, old_c, args.draws)
        print(f"{name} ({len(new_c)} utterances): rank difference {d:+.4f}, bootstrap sd {b.std():.4f}, "
              f"90% interval [{np.percentile(b, 5):+.4f}, {np.percentile(b, 95):+.4f}]")
    return 0


if __name__ == "__main__":
    sys.exit(main())
