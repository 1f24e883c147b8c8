"""Collect evaluation results into the generated end of docs/results.md, and docs/results.json.

docs/results.md is mostly written by hand (the real-speech dev set, each round's packaged model);
this script owns only the part from MARKER to the end of the file and keeps everything above it.

Rows: the model of --main RUN (the packaged one when the tables are regenerated; its
RUN/score.json from `visemenet score`, else the training-time RUN/eval.json), the model it replaced (--previous, a `visemenet score` JSON) and the
ablations (runs/abl_*), each on the held-out voices, held-out texts and real-speech dev splits:
the paper's Table 1/2 measures (activation precision, recall, motion-curve difference) and
phoneme-group accuracy.
    .venv/bin/python scripts/results.py [--main runs/main6] [--previous runs/main3/score.json]
"""
import argparse
import glob
import json
import os
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)
from visemenet_core.safe_io import atomic_write  # noqa: E402  (the repo root is not installed here)

RESULTS_MD = os.path.join(ROOT, "docs", "results.md")
# the generated part starts at this line; an HTML comment, so it does not show on the rendered page
MARKER = "<!-- scripts/results.py writes from here to the end of the file; edit above this line -->"
ABLATIONS = {"full": "full method (same reduced budget)", "audio": "audio-based (x only)",
             "phoneme": "phoneme-based (z, x)", "landmark": "landmark-based (q, x)",
             "gru": "GRU-based", "window": "sliding-window (per-frame MLP)"}
SPLITS = ("test_voices", "test_texts", "real_dev", "holdout")


def _row(name, ev, split):
    e = ev.get(split)
    if not e:
        return None
    ga = e.get("group_accuracy")
    return (f"| {name} | {100 * e['precision']:.1f} | {100 * e['recall']:.1f} | "
            f"{100 * e['curve_difference']:.1f} | {'n/a' if ga is None else f'{100 * ga:.1f}'} | "
            f"{e.get('utterances', '')} |")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--main", default=os.path.join(ROOT, "runs", "main6"))
    ap.add_argument("--previous", default=os.path.join(ROOT, "runs", "main3", "score.json"),
                    help="`visemenet score` JSON of the model the packaged one replaced")
    ap.add_argument("--previous-label", default="main3 (55 + 105 min, no voicewarp)")
    args = ap.parse_args()
    try:
        with open(RESULTS_MD, encoding="utf-8") as f:
            kept = f.read()
    except OSError as ex:
        print(f"{RESULTS_MD}: {ex.strerror}; run this in a checkout that has docs/results.md",
              file=sys.stderr)
        sys.exit(2)
    if MARKER not in kept:
        print(f"{RESULTS_MD}: the line {MARKER!r} is missing; put it where the generated "
              "tables should start (everything below it is replaced)", file=sys.stderr)
        sys.exit(2)
    kept = kept[:kept.index(MARKER)]
    res = {}
    for name in ("score.json", "eval.json"):
        main_eval = os.path.join(args.main, name)
        if os.path.exists(main_eval):
            res["main"] = json.load(open(main_eval))
            res["main_source"] = name
            res["main_model"] = json.load(open(os.path.join(args.main, "model.json"))).get("training", {})
            break
    if args.previous and os.path.exists(args.previous):
        res["previous"] = json.load(open(args.previous))
    for d in sorted(glob.glob(os.path.join(ROOT, "runs", "abl_*"))):
        f = os.path.join(d, "eval.json")
        if os.path.exists(f):
            res[os.path.basename(d)[4:]] = json.load(open(f))
    main_name = os.path.basename(os.path.normpath(args.main))
    L = [MARKER, f"## Training-time tables ({main_name} and the ablations; scripts/results.py)", "",
         "The measures and truth as at the top of this page. "
         f"{main_name} was the packaged model when this part was generated"
         + (f"; the previous one is {args.previous_label.split(' (')[0]}." if "previous" in res else "."),
         ""]
    if res.get("main_source") == "score.json":
        L += [f"{main_name}'s rows: `visemenet score MODEL --corpus corpus/full_v2` (the numpy engine and",
              "the post-processing as shipped), the previous model scored the same way.", ""]
    hdr = ["| model | precision % | recall % | curve diff % | group acc % | utterances |",
           "|---|---|---|---|---|---|"]
    for split in SPLITS:
        rows = []
        if "main" in res:
            t = res.get("main_model", {})
            label = (f"**{main_name}** ({t.get('wall_minutes', '?')} min"
                     + (", warm start from the previous" if t.get("init") else "") + ")")
            rows.append(_row(label, res["main"], split))
        if "previous" in res:
            rows.append(_row(args.previous_label, res["previous"], split))
        for k, label in ABLATIONS.items():
            if k in res:
                rows.append(_row(label, res[k], split))
        rows = [r for r in rows if r]
        if rows:
            L += [f"## {split}", ""] + hdr + rows + [""]
    base = os.path.join(ROOT, "docs", "baseline.json")
    if os.path.exists(base):
        b = json.load(open(base))
        res["baseline"] = b
        n = next(iter(b.values())).get("utterances", "")
        L += ["## The paper's ASR baseline (bench/baseline.py)", "",
              f"English utterances of the held-out voices split ({n}, re-rendered from the manifest):",
              "pocketsphinx phone recognition (allphone) or word recognition + forced alignment, then",
              "the procedural animator; the transcript mode (forced alignment with the true text) as",
              "the upper reference.", "",
              "| method | precision % | recall % | curve diff % | group acc % |", "|---|---|---|---|---|"]
        for k, e in b.items():
            L.append(f"| {k} | {100 * e['precision']:.1f} | {100 * e['recall']:.1f} | "
                     f"{100 * e['curve_difference']:.1f} | {100 * (e['group_accuracy'] or 0):.1f} |")
        L.append("")
    if "main_model" in res:
        L += [f"## {main_name}'s training", "", "```", json.dumps(res["main_model"], indent=1), "```", ""]
    L += ["Ablations: scripts/ablations.sh (each 400 pre-training + 800 joint steps, hidden 128, fc 128,",
          "one thread, on corpus/small: 0.5 h TTS + 0.5 h real speech); their rows are scored on",
          f"corpus/small's own splits (fewer, different utterances than {main_name}'s rows), so",
          f"compare ablations with each other, not with {main_name}. {main_name}: see the",
          "training block above. Regenerate: .venv/bin/python scripts/results.py"]
    with atomic_write(RESULTS_MD) as f:
        f.write(kept + "\n".join(L) + "\n")
    with atomic_write(os.path.join(ROOT, "docs", "results.json")) as f:
        json.dump(res, f, indent=1, default=float)
    print("\n".join(L))


if __name__ == "__main__":
    main()
