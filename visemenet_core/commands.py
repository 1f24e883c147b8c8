"""The core subcommands: features, infer, align, eval."""
from __future__ import annotations

import json
import os
import sys
from typing import List

from .inference import DEFAULT_ENGINE, ENGINES
from .keys.reduce import DEFAULT_DENSITY, DENSITIES, density_help, key_count

AUDIO_EXT = (".wav", ".flac", ".ogg", ".oga", ".mp3", ".aif", ".aiff")


def add_parser(sub) -> None:
    p = sub.add_parser("features", help="print feature frame count, shape and timing of an audio file")
    p.add_argument("audio")
    p.set_defaults(func=cmd_features)

    p = sub.add_parser("infer", help="audio -> Animation JSON/CSV with the trained network")
    p.add_argument("audio", nargs="+", help="audio files or folders")
    g = p.add_mutually_exclusive_group()
    g.add_argument("-o", "--out", help="output file (one input)")
    g.add_argument("--out-dir", help="output folder (one file per input)")
    p.add_argument("--format", choices=("json", "csv"), default="json")
    p.add_argument("--text", help="transcript: use the transcript mode (forced alignment) instead")
    p.add_argument("--density", choices=tuple(DENSITIES), default=DEFAULT_DENSITY,
                   help=f"keys: {density_help()}")
    p.add_argument("--tolerance", type=float, default=None,
                   help="override the density's key tolerance (0-1)")
    p.add_argument("--model", help="model .json (default: the packaged model)")
    p.add_argument("--engine", choices=tuple(ENGINES), default=DEFAULT_ENGINE,
                   help="; ".join(f"{name}: {e.help}" for name, e in ENGINES.items()))
    p.set_defaults(func=cmd_infer)

    p = sub.add_parser("align", help="transcript mode: audio + text -> Animation (pocketsphinx)")
    p.add_argument("audio")
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("--text")
    g.add_argument("--text-file")
    p.add_argument("-o", "--out", required=True)
    p.add_argument("--format", choices=("json", "csv"), default=None)
    p.set_defaults(func=cmd_align)

    p = sub.add_parser("eval", help="score predicted Animation JSON against truth (paper's measures)")
    p.add_argument("pred", help="file or folder of Animation JSON")
    p.add_argument("truth", help="file or folder of Animation JSON")
    p.add_argument("--json", dest="json_out", help="write scores as JSON here")
    p.set_defaults(func=cmd_eval)


def cmd_features(args) -> int:
    from . import audio, features
    a = audio.load(args.audio)
    f = features.compute(a.samples)
    print(f"{a.source}: {a.duration:.3f} s, source rate {a.source_rate} Hz -> {a.rate} Hz")
    print(f"features: {f.shape[0]} frames x {f.shape[1]} (13 MFCC, 26 log mel, 26 SSC), float32")
    print(f"windowed: {f.shape[0]} x {features.N_WINDOWED} (frames t-12 .. t+11)")
    print(f"frame t covers samples [160 t, 160 t + 400) = seconds [0.01 t, 0.01 t + 0.025); "
          f"last frame {f.shape[0] - 1} ends at {(f.shape[0] - 1) * 0.01 + 0.025:.3f} s")
    return 0


def _inputs(paths: List[str]) -> List[str]:
    out = []
    for p in paths:
        if os.path.isdir(p):
            out += sorted(os.path.join(p, f) for f in os.listdir(p) if f.lower().endswith(AUDIO_EXT))
        else:
            out.append(p)
    if not out:
        raise ValueError(f"no audio files found in {', '.join(paths)}")
    return out


def _out_path(inp: str, args, ext: str) -> str:
    if args.out:
        return args.out
    base = os.path.splitext(os.path.basename(inp))[0] + "." + ext
    if args.out_dir:
        os.makedirs(args.out_dir, exist_ok=True)
        return os.path.join(args.out_dir, base)
    return os.path.splitext(inp)[0] + "." + ext


def cmd_infer(args) -> int:
    from . import pipeline
    files = _inputs(args.audio)
    if args.out and len(files) > 1:
        raise ValueError("-o takes one input; use --out-dir for several")
    for f in files:
        anim = pipeline.animate(f, text=args.text, model=args.model, density=args.density,
                                tolerance=args.tolerance,
                                engine=args.engine)
        out = _out_path(f, args, args.format)
        anim.save(out, args.format)
        print(f"{f} -> {out}: {anim.duration:.2f} s, {anim.n_frames} frames, "
              f"{key_count(anim.keys)} keys")
    return 0


def cmd_align(args) -> int:
    from . import pipeline
    text = args.text
    if args.text_file:
        if not os.path.exists(args.text_file):
            raise ValueError(f"{args.text_file}: file not found")
        with open(args.text_file, encoding="utf-8") as fh:
            text = fh.read()
    anim = pipeline.animate_transcript(args.audio, text)
    anim.save(args.out, args.format)
    print(f"{args.audio} -> {args.out}: {anim.duration:.2f} s, "
          f"{len(anim.meta.get('phones', []))} phones aligned")
    return 0


def cmd_eval(args) -> int:
    from . import evaluate
    overall, rows = evaluate.evaluate_paths(args.pred, args.truth)
    print(evaluate.format_table(overall, f"{args.pred} vs {args.truth} ({len(rows)} clips)"))
    if args.json_out:
        evaluate.write_json(overall, rows, args.json_out)
    return 0
