"""Post-processing settings against the real-speech kit's measures, on gold-labelled real speech.

    .venv/bin/python bench/tune_post.py [--model M] [--labels corpus/realspeech] [--split realspeech_train]
    .venv/bin/python bench/tune_post.py --model M --write OUT.json     # fit M's closure-event gates
        [--corpus corpus/v3c:test_voices]                               # ... and check them on TTS

The network runs once per utterance (numpy engine, as shipped); each setting of the closure
post-processing (postprocess.ClosureSettings: the closure events' activation and joint
(activation x group posterior) gates, their hold and ramp, the minimum closure run, the snap peak
and the snapped closures' sharpening) is then scored with the shape, lip-closure,
false-closure and rest measures, starting from the model's own settings (model_io.Model.closures).
Tune on the training speakers' gold labels (the default split), report on realspeech_dev
(bench/real_dev.py).

--write (round 23): the closure events' gates depend on how sure the network is at a bilabial (a
model trained with --closure-frames bilabial peaks lower there), so they are fitted per model, as
its thresholds are: over GATE_GRID (crossed with DIP_ACT_GRID, the dip events' activation gate,
since round 30), the setting of the best shape + lip closure + rest on the split, among those
whose false closures stay within FALSE_SLACK of the model's own settings' (a lower gate buys
closures with false ones); of those within 1e-4 of the best, the fewest false closures, then the
nearest to the model's own. The copy carries them as its "closures" (weights
and thresholds as they were). Round 23 fitted them on realspeech_dev: the training speakers,
which the network was trained on, close 0.99 of their bilabials at any gate (docs/model.md).

--corpus DIR[:SPLIT] (round 24; default split test_voices) adds a second truth to every line: lip
closure and false closures on a built corpus's held-out TTS voices, whose phoneme-group track
marks each M/B/P (about 1,100 bilabials in corpus/v3c's test_voices against the dev set's 197).
With --write the fit refuses a gate that loses more than CHECK_SLACK of lip closure there: a
gate that the dev set's few bilabials favour but the larger truth does not has fitted the dev
set, not the network (round 24: a higher gate split one dev run of evidence in two and gained a
bilabial that the TTS voices and the Italian voice lose at the same gate).

--robust (round 28; with --write) fits under the install guard's own degraded-dev condition too
(training/cli.closures_hold): the gold dev utterances under each of training/cli.DEGRADATIONS
(white noise at 20 dB, the telephone band); a gate under which the copy would close more than
ROBUST_SLACK fewer of their bilabials than the packaged model does is refused, and so are the
model's own gates. Round 27's fit chose gates that the guard then refused (186 against 188
bilabials through the telephone band) while the grid held settings that pass it.
"""
from __future__ import annotations

import argparse
import os
import sys
from typing import NamedTuple, Optional

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from visemenet_core import features, model_io, mouth_measures as mm, pipeline, postprocess as P  # noqa: E402
from visemenet_core.audio import load  # noqa: E402
from visemenet_core.schema import PHONEME_GROUPS  # noqa: E402
from visemenet_core.training.corpus import dataset, realspeech  # noqa: E402



class Cached(NamedTuple):
    """One real utterance, run once, for scoring post-processing settings."""
    phones: list              # truth: realspeech.phones_of (seconds)
    out: object               # the engine's outputs (inference.EngineOutputs; 10 ms frames)
    thresholds: np.ndarray    # (29,) the model's activation thresholds
    closures: P.ClosureSettings  # the model's closure steps (model_io.Model.closures)
    level: np.ndarray         # (T,) log frame energy, nats (features.level), for the pause
                              # gate's word tails
    speaker: str              # the label line's speaker (the goal is per held-out speaker)


def outputs(labels, model, degrade=None):
    """Cached rows of each label line with truth (realspeech.truth_rows: the gold alignment; an
    espeak_dtw line's own phones). degrade: optional (16 kHz samples, the line's file) -> samples
    (a training/cli.Degradation's apply), run on each recording first."""
    eng = pipeline.get_engine(model)
    for ln in labels:
        rows = realspeech.truth_rows(ln)
        if not rows:
            continue
        x = load(realspeech.audio_path(ln)).samples
        feats = features.compute(x if degrade is None else degrade(x, ln["file"]))
        out = eng.run(feats, outputs=("z", "a", "v", "j"))
        yield Cached(realspeech.phones_of(rows), out, eng.model.thresholds, eng.model.closures,
                     features.level(feats), ln["speaker"])


class CorpusCached(NamedTuple):
    """One utterance of a built corpus, run once: the closure measures' second truth."""
    bilabial: np.ndarray      # (T,) bool: the frames whose phoneme group is MBP
    out: object               # the engine's outputs (inference.EngineOutputs; 10 ms frames)
    thresholds: np.ndarray    # (29,) the model's activation thresholds
    level: np.ndarray         # (T,) log frame energy, nats (features.level)


def corpus_outputs(folder: str, split: str, model):
    """CorpusCached rows of every utterance of a corpus split (stored features, as built)."""
    eng = pipeline.get_engine(model)
    mbp = PHONEME_GROUPS.index("MBP")
    for u in dataset.iter_split(folder, split, mmap=True):
        feats = np.asarray(u.feats)
        out = eng.run(feats, outputs=("z", "a", "v", "j"))
        yield CorpusCached(np.asarray(u.groups) == mbp, out, eng.model.thresholds, features.level(feats))


def corpus_kit(rows, closures: P.ClosureSettings) -> dict:
    """Lip closure and false closures pooled over CorpusCached rows with `closures`."""
    c = mm.MouthCounts()
    for r in rows:
        c.add(mm.measure_closures_at_frames(r.bilabial, P.to_dense(r.out, r.thresholds, closures, level=r.level)))
    return c.scores()


GATE_GRID = [(act, joint) for act in (0.25, 0.3, 0.4) for joint in (0.06, 0.08, 0.1, 0.12, 0.15)]
DIP_ACT_GRID = (0.4, 0.5)   # round 30: the dip events' activation gate (step 4b), fitted with the
                            # event gates (a network less sure at bilabials peaks lower in a dip too)
FALSE_SLACK = 0.01      # false closures (share of closure runs on no M/B/P) a gate fit may add
CHECK_SLACK = 0.002     # lip closure on the corpus check (--corpus) a gate fit may lose: round 24's
                        # dev fit of a5 bought one dev bilabial with 0.3 points of TTS closures


def kit(cache, thresholds=None, closures: Optional[P.ClosureSettings] = None) -> dict:
    """The kit's measures pooled over Cached rows, post-processed as shipped with `closures` and
    `thresholds` (default: each row's model's)."""
    c = mm.MouthCounts()
    for row in cache:
        thr = np.asarray(row.thresholds if thresholds is None else thresholds)
        cs = row.closures if closures is None else closures
        c.add(mm.measure_curves(row.phones, P.to_dense(row.out, thr, cs, level=row.level)))
    return c.scores()


def _sum(s: dict) -> float:
    return s["shape"] + (s["closure"] or 0) + (s["rest"] or 0)


class RobustCheck(NamedTuple):
    """One of the install guard's degradations, as the gate fit scores it (--robust)."""
    name: str                 # the degradation (training/cli.Degradation.name)
    rows: list                # Cached rows of the gold dev utterances under it, for the model fitted
    reference: int            # bilabials of those the packaged model closes under it (the guard's bar)


def robust_checks(labels_dir: str, model: str, log=print) -> list:
    """RobustCheck of each of the install guard's DEGRADATIONS on the gold-truth realspeech_dev
    lines of labels_dir, the reference from the packaged model as `visemenet score --install
    --real-labels` measures it (training/cli.kit_scores). The guard pools the gold lines of every
    --real-labels folder; only corpus/realspeech has gold dev lines (the Debian voices' are
    espeak_dtw labels), so labels_dir is that folder. Raises ImportError without scipy (the
    telephone channel)."""
    from visemenet_core.training.cli import DEGRADATIONS, kit_scores
    gold = [ln for ln in realspeech.read_labels(labels_dir, "realspeech_dev") if ln.get("gold_phones")]
    out = []
    for d in DEGRADATIONS:
        ref = kit_scores(model_io.default_path(), [labels_dir], d.apply)["all gold"]["closed_bilabials"]
        out.append(RobustCheck(d.name, list(outputs(gold, model, d.apply)), int(ref)))
        log(f"{d.name}: the packaged model closes {ref} bilabials of the gold dev set")
    return out


def _robust_miss(robust, closures: P.ClosureSettings) -> str:
    """'' when `closures` keeps the closures of every RobustCheck within ROBUST_SLACK of its
    reference, else why not (for the fit's log)."""
    from visemenet_core.training.cli import ROBUST_SLACK
    for r in robust:
        hits = kit(r.rows, closures=closures)["closed_bilabials"]
        if hits < r.reference - ROBUST_SLACK:
            return f"{r.name}: {hits} bilabials closed, the packaged model {r.reference}"
    return ""


class GateFit(NamedTuple):
    """What fit_gates chose, with the check scores it already has (main reports them)."""
    closures: Optional[P.ClosureSettings]  # start with the chosen event_act, event_joint, dip_act
                                      # (None: no setting passes the robust checks)
    check_start: Optional[dict]       # corpus_kit scores of the check rows under start (None: no check)
    check_fitted: Optional[dict]      # ... under the chosen settings


def fit_gates(cache, start: P.ClosureSettings, log=print, check=(), robust=()) -> GateFit:
    """start with the (event_act, event_joint) of GATE_GRID and the dip_act of DIP_ACT_GRID (dip
    events on at start's depth, or DIP_DB where start has them off: a record from before round 30;
    start itself with its lead events on, LEAD_FRAMES where it has them off: before round 33)
    that scores the best shape + closure + rest on cache, among those whose false closures stay
    within FALSE_SLACK of start's and, with check (CorpusCached rows: the second truth), whose lip
    closure there stays within CHECK_SLACK of start's, and, with robust (RobustCheck), that keep the install guard's
    degraded closures (start's own gates too); of the settings within 1e-4 of the best, the fewest
    false closures, then the nearest to start. Returns that choice (start where no setting
    passes: None) with check's scores under start and under it."""
    if not start.lead_frames:       # a record from before round 33: fitted with its lead events on
        start = start._replace(lead_frames=P.LEAD_FRAMES)
    base = kit(cache, closures=start)
    base_check = corpus_kit(check, start) if check else None
    start_miss = _robust_miss(robust, start)
    log(f"start {start.event_act:g} / {start.event_joint:g} / dip act {start.dip_act:g} "
        f"({start.dip_db:g} dB): {_line(base)}{_check_line(base_check)}"
        f"{f'  (refused: {start_miss})' if start_miss else ''}")
    dip_db = start.dip_db or P.DIP_DB
    scored = [] if start_miss else [(start, base, base_check)]
    for (act, joint), dip_act in ((g, d) for g in GATE_GRID for d in DIP_ACT_GRID):
        cs = start._replace(event_act=act, event_joint=joint, dip_act=dip_act, dip_db=dip_db)
        s = kit(cache, closures=cs)
        c = corpus_kit(check, cs) if check else None
        why = ""
        if (s["false_closure"] or 0) > (base["false_closure"] or 0) + FALSE_SLACK:
            why = "too many false closures"
        elif c and (c["closure"] or 0) < (base_check["closure"] or 0) - CHECK_SLACK:
            why = "loses closures on the corpus"
        else:
            why = _robust_miss(robust, cs)
        log(f"  act {act:g} joint {joint:g} dip act {dip_act:g}: {_line(s)}{_check_line(c)}"
            f"{f'  ({why})' if why else ''}")
        if not why:
            scored.append((cs, s, c))
    if not scored:
        log("no gate setting keeps the degraded closures: the install guard would refuse this "
            "model at any of them")
        return GateFit(None, base_check, None)
    top = max(_sum(s) for _, s, _ in scored)
    near = [x for x in scored if _sum(x[1]) >= top - 1e-4]
    dist = lambda cs: (abs(cs.event_act - start.event_act) + abs(cs.event_joint - start.event_joint)
                       + abs(cs.dip_act - start.dip_act))
    best, _, best_check = min(near, key=lambda x: ((x[1]["false_closure"] or 0), dist(x[0])))
    return GateFit(best, base_check, best_check)


def _check_line(s: Optional[dict]) -> str:
    """' | corpus closure C false F' of corpus_kit scores, '' without them."""
    if not s:
        return ""
    return f" | corpus closure {s['closure'] or 0:.3f} false {s['false_closure'] or 0:.3f}"


def _check(rows, closures: P.ClosureSettings) -> str:
    """_check_line of CorpusCached rows under `closures`, '' without rows."""
    return _check_line(corpus_kit(rows, closures)) if rows else ""


def _line(s: dict) -> str:
    return (f"shape {s['shape']:.3f} closure {s['closure'] or 0:.3f} "
            f"false {s['false_closure'] or 0:.3f} rest {s['rest'] or 0:.3f}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--model", default=None)
    ap.add_argument("--labels", default="corpus/realspeech")
    ap.add_argument("--split", default="realspeech_train")
    ap.add_argument("--write", default=None, metavar="OUT.json",
                    help="fit the closure events' gates on the split and write a copy of --model "
                         "that carries them")
    ap.add_argument("--robust", action="store_true",
                    help="with --write: refuse a gate under which the install guard would refuse "
                         "the copy (bilabials closed on the gold dev set under white noise and the "
                         "telephone band, against the packaged model's)")
    ap.add_argument("--corpus", default=None, metavar="DIR[:SPLIT]",
                    help="also report lip closure and false closures on a built corpus's split "
                         "(default split test_voices; truth: its phoneme-group track); with "
                         "--write the fit refuses a gate that loses closures there")
    a = ap.parse_args(argv)
    if a.write and not a.model:
        ap.error("--write needs --model MODEL.json (the model whose gates to fit)")
    if a.write and os.path.abspath(a.write) == os.path.abspath(a.model):
        ap.error("--write must name a new file, not the model itself")
    if a.write and not os.path.isdir(os.path.dirname(os.path.abspath(a.write))):
        ap.error(f"--write {a.write}: its folder does not exist; create it first (checked before "
                 f"the minutes of scoring)")
    if a.robust and not a.write:
        ap.error("--robust goes with --write (it is a condition of the gate fit)")
    try:
        labels = realspeech.read_labels(a.labels, a.split)
    except FileNotFoundError as e:
        print(f"tune_post: {e}", file=sys.stderr)
        return 2
    cache = list(outputs(labels, a.model))
    if not cache:
        ap.error(f"{a.labels}: no utterance of split {a.split} has truth to tune on")
    print(f"{len(cache)} utterances")
    check = []
    if a.corpus:
        folder, _, split = a.corpus.partition(":")
        try:
            check = list(corpus_outputs(folder, split or "test_voices", a.model))
        except (ValueError, FileNotFoundError) as e:
            print(f"tune_post: --corpus {a.corpus}: {e}", file=sys.stderr)
            return 2
        if not check:
            print(f"tune_post: --corpus {a.corpus}: no utterances to check on", file=sys.stderr)
            return 2
        print(f"{len(check)} corpus utterances ({folder}:{split or 'test_voices'})")
    D = cache[0].closures
    if a.write:
        try:
            robust = robust_checks(a.labels, a.model) if a.robust else ()
        except ImportError as ex:       # the telephone channel needs scipy (the train extra)
            print(f"tune_post: --robust scores the dev set through the telephone band, which "
                  f"needs {ex.name}: pip install -e '.[train]'", file=sys.stderr)
            return 2
        fit = fit_gates(cache, D, check=check, robust=robust)
        if fit.closures is None:
            print(f"not written: no gate setting of the grid keeps {a.model}'s closures under the "
                  f"install guard's degradations", file=sys.stderr)
            return 1
        best, fitted = fit.closures, _check_line(fit.check_fitted)
        how = (f"bench/tune_post.py --labels {a.labels} --split {a.split} "
               f"{f'--corpus {a.corpus} ' if a.corpus else ''}{'--robust ' if a.robust else ''}"
               f"--write: act {best.event_act:g}, joint {best.event_joint:g}, "
               f"dip act {best.dip_act:g}{fitted}")
        try:
            model_io.save_copy(a.model, a.write, {"closures": best._asdict()}, {"closures": how})
        except OSError as e:            # safe_io.OutputError names the file and what to do
            print(f"tune_post: {e}", file=sys.stderr)
            return 2
        print(f"wrote {a.write}: event_act {best.event_act:g}, event_joint {best.event_joint:g}, "
              f"dip_act {best.dip_act:g}")
        if check:
            print(f"corpus check, the model's own gates{_check_line(fit.check_start)}; fitted{fitted}")
        return 0
    grid = [D, D._replace(event_act=1.01, dip_db=0.0)]          # event_act 1.01, dip_db 0: no closure events
    grid += [D._replace(dip_db=0.0)]                            # no dip events (before round 30)
    grid += [D._replace(lead_frames=n) for n in (0, 3, 8)]       # lead events (round 33): off, on
    grid += [D._replace(dip_act=act, dip_joint=joint, dip_db=db)
             for act, joint, db in ((0.4, 0.07, 6.5), (0.5, 0.05, 6.5), (0.5, 0.07, 4.3), (0.5, 0.07, 8.7))]
    grid += [D._replace(event_act=act, event_joint=joint)
             for act, joint in ((0.6, 0.12), (0.3, 0.08), (0.3, 0.1), (0.3, 0.15), (0.3, 0.2))]
    grid += [D._replace(event_hold_max=h, event_ramp=r) for h, r in ((1, 2), (3, 2), (2, 4), (99, 4))]
    grid += [D._replace(sharpen=k) for k in (1.0, 2.0, 4.0)]
    grid += [D._replace(min_run=6), D._replace(snap_peak=0.6), D._replace(snap_peak=0.8)]
    for cs in grid:
        s = kit(cache, closures=cs)
        print(f"{cs}: {_line(s)}{_check(check, cs)}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
