"""Where the lips close, and why: each closure run of a model's curves on gold-labelled real speech,
true or false, and whether only the closure events (postprocess step 4) close it.

    .venv/bin/python bench/closure_runs.py [--model M] [--labels corpus/realspeech] [--split realspeech_dev]

A closure run is a run of frames with MBP >= mouth_measures.CLOSED in the curves as shipped
(numpy engine, post-processing with the model's own thresholds and gates); it is true when it
meets an aligned M, B or P (+- 30 ms, as the kit's lip closure counts it), false otherwise (the
kit's false closures). It is "events only" when the same curves without the closure events
(event_act 1.01, dip_db 0) have no closed frame in it. For each kind the table gives the percentiles of
what the post-processing could tell them apart by: the MBP activation's peak over the run, the
phoneme-group stage's MBP posterior's peak, and the frame level's dip (nats: the run's lowest
level, +-2 frames, under the quieter of the loudest levels in the 120 ms either side), then the
truth phones at the false runs' middle frames. Round 28 (docs/model.md): the events' true and
false runs look alike on all three.

Then the aligned M/B/P that no closed frame meets (the kit's missed lip closures), counted by
where they stand (bilabial_context: the clip's first phone, after a pause, between vowels, beside
a consonant, before a pause), with the same peaks over each one's +- 30 ms span. Round 33: 38 of
the held-out Italian voice's 80 misses were the first phone of a clip trimmed to its P's release
(postprocess step 4c). --labels reads gold alignments and the espeak_dtw route's own phones alike
(realspeech.truth_rows); --speaker keeps one speaker.
    .venv/bin/python bench/closure_runs.py --labels corpus/realspeech_debian2 --speaker asterisk-it-IT-m-Carlo
"""
from __future__ import annotations

import argparse
import os
import sys
from collections import Counter
from typing import List, NamedTuple, Optional

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)
sys.path.insert(0, os.path.join(ROOT, "bench"))

from visemenet_core import mouth_measures as mm, postprocess as P  # noqa: E402
from visemenet_core.keys.poses import true_runs  # noqa: E402
from visemenet_core.schema import CHANNEL_INDEX  # noqa: E402
from visemenet_core.training.corpus import realspeech  # noqa: E402
import tune_post  # noqa: E402

DIP_CONTEXT = 12      # frames either side of a run whose loudest level the dip is measured from
DIP_INSIDE = 2        # frames either side of the run that count as inside it


class ClosureRun(NamedTuple):
    """One run of closed frames in one utterance's curves."""
    first: int              # first closed frame (10 ms frames from the clip's start)
    end: int                # one past the last
    true: bool              # it meets an aligned M/B/P (+- mouth_measures.CLOSURE_SLACK_S)
    events_only: bool       # without the closure events none of its frames is closed
    act_peak: float         # the MBP activation probability's peak over the run
    group_peak: float       # the phoneme-group stage's MBP posterior's peak over the run
    dip: float              # nats: the level's dip (module docstring); nan without a level
    phone: str              # the truth phone at its middle frame (phone_key; "pause" in none)


def closure_runs(row: "tune_post.Cached") -> List[ClosureRun]:
    """The ClosureRuns of one cached utterance, post-processed with its model's own settings."""
    dense = P.to_dense(row.out, row.thresholds, row.closures, level=row.level)
    no_events = P.to_dense(row.out, row.thresholds, row.closures._replace(event_act=1.01, dip_db=0.0),
                           level=row.level)
    closed, closed0 = mm._closed(dense), mm._closed(no_events)
    T = len(closed)
    spans = mm._bilabial_spans(row.phones, T, mm.DENSE_FPS)
    truth = mm.truth_track(row.phones, T, mm.DENSE_FPS)
    group = P.group_posteriors(row.out["z"])[:, P.MBP_GROUP]
    act = np.asarray(row.out["a"])[:, CHANNEL_INDEX["MBP"]]
    runs = list(zip(*true_runs(closed)))
    false = set(mm._false_runs(runs, spans))      # the kit's own false closures
    out = []
    for t, u in runs:
        dip = float("nan")
        if row.level is not None:
            L = row.level
            inner = L[max(t - DIP_INSIDE, 0):min(u + DIP_INSIDE, T)].min()
            dip = float(min(L[max(t - DIP_CONTEXT, 0):t + 1].max(), L[u - 1:min(u + DIP_CONTEXT, T)].max()) - inner)
        out.append(ClosureRun(int(t), int(u), (t, u) not in false,
                              not closed0[t:u].any(), float(act[t:u].max()), float(group[t:u].max()),
                              dip, mm.phone_key(truth[(t + u - 1) // 2]) or "pause"))
    return out


VOWEL_KEYS = frozenset("AA AE AH AO AW AY EH ER EY IH IY OW OY UH UW".split())  # ARPAbet vowels
CLIP_START_S = 0.1    # a bilabial that starts this soon after the clip's start is its first sound


class Bilabial(NamedTuple):
    """One aligned M/B/P and the network's evidence over its +- CLOSURE_SLACK_S span."""
    missed: bool            # no closed frame in the span (the kit counts its lip closure missed)
    start: float            # seconds: the phone's start in the clip
    phone: str              # M, B or P (phone_key)
    context: str            # bilabial_context
    act_peak: float         # the MBP activation probability's peak over the span
    group_peak: float       # the phoneme-group stage's MBP posterior's peak over the span


def bilabial_context(phones, i: int) -> str:
    """Where phones[i] stands: "clip start" (the clip's first sounding phone, starting within
    CLIP_START_S: a trim cut its closure off), "after a pause" (a silence, or a gap of 10 ms or
    more, before it), "between vowels", "before a pause", else "beside a consonant"."""
    p = phones[i]
    prev = next((q for q in reversed(phones[:i]) if mm.phone_key(q.label)), None)
    if prev is None and p.start < CLIP_START_S:
        return "clip start"
    before = phones[i - 1] if i else None
    if before is None or not mm.phone_key(before.label) or p.start - before.end >= 0.01:
        return "after a pause"
    after = phones[i + 1] if i + 1 < len(phones) else None
    if after is None or not mm.phone_key(after.label):
        return "before a pause"
    if mm.phone_key(before.label) in VOWEL_KEYS and mm.phone_key(after.label) in VOWEL_KEYS:
        return "between vowels"
    return "beside a consonant"


def bilabials(row: "tune_post.Cached") -> List[Bilabial]:
    """Every aligned M/B/P of one cached utterance, its curves post-processed with its model's
    own settings."""
    dense = P.to_dense(row.out, row.thresholds, row.closures, level=row.level)
    closed = mm._closed(dense)
    group = P.group_posteriors(row.out["z"])[:, P.MBP_GROUP]
    act = np.asarray(row.out["a"])[:, CHANNEL_INDEX["MBP"]]
    at = [i for i, p in enumerate(row.phones) if mm.phone_key(p.label) in mm.CLOSURE_PHONES]
    spans = mm._bilabial_spans(row.phones, len(closed), mm.DENSE_FPS)    # the same order
    out = []
    for i, (a, b) in zip(at, spans):
        p = row.phones[i]
        out.append(Bilabial(not closed[a:b].any(), float(p.start), mm.phone_key(p.label),
                            bilabial_context(row.phones, i),
                            float(act[a:b].max()) if b > a else 0.0,
                            float(group[a:b].max()) if b > a else 0.0))
    return out


def missed_table(found: List[Bilabial]) -> str:
    """Per context: bilabials, missed, and the missed ones' activation and group peaks."""
    contexts = sorted({m.context for m in found})
    lines = ["| context | bilabials | missed | missed: MBP activation peak | MBP group posterior peak |",
             "|---|---|---|---|---|"]
    for c in sorted(contexts, key=lambda c: -sum(m.missed for m in found if m.context == c)):
        allc = [m for m in found if m.context == c]
        miss = [m for m in allc if m.missed]
        lines.append(f"| {c} | {len(allc)} | {len(miss)} | {_pct([m.act_peak for m in miss])} | "
                     f"{_pct([m.group_peak for m in miss])} |")
    return "\n".join(lines)


def _pct(values) -> str:
    v = np.asarray(values, float)
    v = v[np.isfinite(v)]
    if not len(v):
        return "-"
    q = np.percentile(v, [25, 50, 75])
    return f"{q[1]:.2f} ({q[0]:.2f}-{q[2]:.2f})"


def table(runs: List[ClosureRun]) -> str:
    """The markdown table of the module docstring, then the false runs' phones."""
    kinds = [("true, events only", lambda r: r.true and r.events_only),
             ("false, events only", lambda r: not r.true and r.events_only),
             ("true, activation", lambda r: r.true and not r.events_only),
             ("false, activation", lambda r: not r.true and not r.events_only)]
    lines = ["| closure runs | count | MBP activation peak, median (25th-75th) | MBP group posterior peak "
             "| level dip (nats) | frames closed |", "|---|---|---|---|---|---|"]
    for name, keep in kinds:
        rs = [r for r in runs if keep(r)]
        lines.append(f"| {name} | {len(rs)} | {_pct([r.act_peak for r in rs])} | "
                     f"{_pct([r.group_peak for r in rs])} | {_pct([r.dip for r in rs])} | "
                     f"{_pct([r.end - r.first for r in rs])} |")
    false_at = Counter(r.phone for r in runs if not r.true)
    lines.append("")
    lines.append("false runs by truth phone: " + ", ".join(f"{p} {n}" for p, n in false_at.most_common()))
    return "\n".join(lines)


def main(argv: Optional[List[str]] = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--model", default=None, help="model file (default: the packaged one)")
    ap.add_argument("--labels", default="corpus/realspeech")
    ap.add_argument("--split", default="realspeech_dev")
    ap.add_argument("--speaker", default=None, help="only this speaker's utterances (exact name)")
    a = ap.parse_args(argv)
    try:
        labels = [ln for ln in realspeech.read_labels(a.labels, a.split) if realspeech.truth_rows(ln)
                  and (a.speaker is None or ln["speaker"] == a.speaker)]
    except FileNotFoundError as e:
        print(f"closure_runs: {e}", file=sys.stderr)
        return 2
    if not labels:
        print(f"closure_runs: {a.labels}: no utterance with truth in split {a.split}"
              f"{f' for speaker {a.speaker!r}' if a.speaker else ''}", file=sys.stderr)
        return 2
    rows = list(tune_post.outputs(labels, a.model))
    runs = [r for row in rows for r in closure_runs(row)]
    print(f"{len(labels)} utterances, {len(runs)} closure runs, {sum(not r.true for r in runs)} false")
    print(table(runs))
    found = [b for row in rows for b in bilabials(row)]
    print(f"\n{len(found)} aligned M/B/P, {sum(b.missed for b in found)} with no closed frame:")
    print(missed_table(found))
    return 0


if __name__ == "__main__":
    sys.exit(main())
