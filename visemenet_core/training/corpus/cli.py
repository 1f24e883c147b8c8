"""`visemenet corpus build --out DIR --hours N [--seed S] [--workers W] [--tiny] [--voice-groups G,G]`."""
from __future__ import annotations

import sys


def add_parser(subparsers) -> None:
    from .debian_voices import DEBIAN_VOICES   # the help names the registry's voices
    from .voices import DEFAULT_GROUPS, GROUP_SHARE
    langs = "/".join(v.language for v in DEBIAN_VOICES)
    p = subparsers.add_parser("corpus", help="build the synthetic + real training corpus")
    sub = p.add_subparsers(dest="corpus_command", metavar="SUBCOMMAND")
    b = sub.add_parser("build", help="render, augment and label the corpus into shards (resumable)")
    b.add_argument("--out", required=True, help="output folder (resumes a build already there)")
    b.add_argument("--hours", type=float, default=10.0, help="hours of training audio (default 10)")
    b.add_argument("--seed", type=int, default=0, help="random seed (same seed, same corpus)")
    b.add_argument("--workers", type=int, default=None, help="processes (default: 2 or the cores)")
    b.add_argument("--tiny", action="store_true",
                   help="a few utterances per engine and split (CI); --hours is ignored")
    b.add_argument("--nice", type=int, default=0, help="niceness of the worker processes")
    b.add_argument("--real-labels", action="append", default=None, metavar="DIR",
                   help="a `corpus label-real` folder: adds the realspeech_dev/_train splits "
                        "(repeat for several, e.g. corpus/realspeech and corpus/realspeech_debian)")
    b.add_argument("--pause-bank", default=None, metavar="DIR",
                   help="a `corpus label-real` folder: half the noisy pauses of the training "
                        "utterances get a real pause noise (a breath, a click, a sniff) cut from "
                        "its training speakers' pauses instead of a synthetic one (pause_bank.py)")
    b.add_argument("--voice-groups", default=",".join(DEFAULT_GROUPS), metavar="G,G",
                   help=f"TTS voice groups, comma-separated, of {', '.join(GROUP_SHARE)} (default "
                        f"{','.join(DEFAULT_GROUPS)}); another set builds an add-on corpus of those "
                        "voices without the asterisk prompts (e.g. festival_it: the Italian "
                        "festival voices, for train --extra-corpus)")
    from .augment import DEGRADED_SNR_DB
    b.add_argument("--degraded-copies", type=int, default=0, metavar="N",
                   help="with --real-labels: N more copies of each real training utterance, each "
                        f"with noise at {DEGRADED_SNR_DB[0]:g}-{DEGRADED_SNR_DB[1]:g} dB, through the "
                        "telephone band, or both (augment.draw_degraded)")
    b.set_defaults(func=_build)
    r = sub.add_parser("label-real", help="phone labels for the shared real speech (forced "
                       "alignment, or recognition then alignment), or with --debian for the Debian "
                       f"{langs} asterisk voices (espeak-ng rendering + DTW); resumable")
    r.add_argument("--out", required=True, help="output folder (labels.jsonl)")
    r.add_argument("--workers", type=int, default=2, help="processes (default 2)")
    r.add_argument("--root", default=None, help="the realspeech folder (default: shared/data/realspeech)")
    r.add_argument("--debian", action="store_true",
                   help="label the Debian " + ", ".join(v.package for v in DEBIAN_VOICES if v.default) + " voices instead "
                        "(route espeak_dtw; needs those packages and ffmpeg), e.g. --out "
                        "corpus/realspeech_debian --workers 1")
    r.add_argument("--voice", action="append", default=None, metavar="SPEAKER",
                   choices=[v.speaker for v in DEBIAN_VOICES],
                   help="with --debian: this voice (repeatable; default: "
                        + ", ".join(v.speaker for v in DEBIAN_VOICES if v.default) + "; also "
                        + ", ".join(v.speaker for v in DEBIAN_VOICES if not v.default) + ")")
    r.set_defaults(func=_label_real)
    p.set_defaults(func=lambda args: (p.print_help(), 1)[1])


def _build(args) -> int:
    from .build import build
    log = lambda msg: print(msg, file=sys.stderr, flush=True)
    groups = [g.strip() for g in args.voice_groups.split(",") if g.strip()]
    s = build(args.out, 0.0 if args.tiny else args.hours, args.seed, args.workers, args.tiny,
              args.nice, log=log, real_labels=args.real_labels, pause_bank=args.pause_bank,
              voice_groups=groups, degraded_copies=args.degraded_copies)
    print(f"corpus in {args.out}: {s['hours']} hours per split, "
          f"{s['train_voice_configurations']} training voice configurations, "
          f"{s['failures']} failed utterances, {s['build_wall_seconds']} s")
    return 0 if s["complete"] else 1


def _label_real(args) -> int:
    from . import realspeech
    log = lambda msg: print(msg, file=sys.stderr, flush=True)
    if args.voice and not args.debian:
        print("visemenet corpus label-real: --voice picks Debian voices; add --debian", file=sys.stderr)
        return 2
    if args.debian:
        try:
            voices = [v for v in realspeech.DEBIAN_VOICES
                      if (v.speaker in args.voice if args.voice else v.default)]
            lines = realspeech.label_debian(args.out, args.workers, log, voices=voices)
        except FileNotFoundError as ex:
            print(f"visemenet corpus label-real --debian: {ex}", file=sys.stderr)
            return 2
        by = {}
        for ln in lines:
            n, ok = by.get((ln["speaker"], ln["split"]), (0, 0))
            by[(ln["speaker"], ln["split"])] = (n + 1, ok + bool(ln["phones"]))
        for (spk, split), (n, ok) in sorted(by.items()):
            print(f"  {spk} ({split}): {ok} of {n} prompts labelled")
    else:
        lines = realspeech.label_all(args.out, args.workers, args.root or realspeech.REALSPEECH_DIR, log)
    ok = sum(1 for ln in lines if ln["phones"])
    print(f"{args.out}/labels.jsonl: {ok} of {len(lines)} utterances labelled")
    return 0
