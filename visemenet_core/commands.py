"""The core subcommands: features, infer, align, eval."""
from __future__ import annotations

import math
import os
import sys
from typing import Dict, List, Optional, Tuple

from . import safe_io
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
    p.add_argument("--channel", type=int, default=None,
                   help="read this channel only (1 = first/left); default: the mono mix")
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


def unit_interval(name: str, value: Optional[float]) -> Optional[float]:
    """An option in (0, 1] (argparse's float() takes "nan" and "inf"); ValueError otherwise."""
    if value is not None and not (math.isfinite(value) and 0 < value <= 1):
        raise ValueError(f"{name} must be a number in (0, 1], got {value}")
    return value


def plan_outputs(files: List[str], out: Optional[str], out_dir: Optional[str],
                 ext: str) -> List[Tuple[str, str]]:
    """(input, output) pairs, all checked before any work (safe_io.check_output): no output is a
    folder or an input, and no two inputs share an output (a.wav + a.flac -> a.json would lose
    one silently); OutputError naming the files otherwise."""
    if out and len(files) > 1:
        raise ValueError("-o takes one input; use --out-dir for several")
    if out_dir:
        safe_io.check_out_dir(out_dir, create=False)
    pairs = []
    for f in files:
        if out:
            o = out
        else:
            base = os.path.splitext(os.path.basename(f))[0] + "." + ext
            o = os.path.join(out_dir, base) if out_dir else os.path.splitext(f)[0] + "." + ext
        pairs.append((f, o))
    seen: Dict[str, str] = {}
    for f, o in pairs:
        key = os.path.normcase(os.path.realpath(o))
        if key in seen:
            raise safe_io.OutputError(f"{o}: both {seen[key]} and {f} would be written here; "
                                      f"rename one of them or run them separately")
        seen[key] = f
    if out_dir:
        safe_io.check_out_dir(out_dir)          # created only once the plan is sound
    for f, o in pairs:
        safe_io.check_output(o, files)
    return pairs


def _warn(command: str, anim) -> None:
    for w in anim.meta.get("warnings", ()):
        print(f"visemenet {command}: warning: {w}", file=sys.stderr)


def cmd_infer(args) -> int:
    """Every option and output checked first; then each file: a bad audio file is reported and
    skipped, the rest are written; exit 2 when any failed."""
    from . import pipeline
    from .audio import AudioError
    unit_interval("--tolerance", args.tolerance)
    if args.channel is not None and args.channel < 1:
        raise ValueError(f"--channel counts from 1 (the first/left channel), got {args.channel}")
    if args.text is not None and not args.text.strip():
        raise ValueError("--text is empty; give the dialogue line or leave --text out")
    pairs = plan_outputs(_inputs(args.audio), args.out, args.out_dir, args.format)
    if not args.text:
        pipeline.get_engine(args.model, args.engine)     # a bad model fails before any audio is read
    channel = None if args.channel is None else args.channel - 1
    failed = []
    for f, out in pairs:
        try:
            anim = pipeline.animate(f, text=args.text, model=args.model, density=args.density,
                                    tolerance=args.tolerance, engine=args.engine, channel=channel)
        except AudioError as ex:
            if len(pairs) == 1:
                raise
            print(f"visemenet infer: error: {ex}; skipped", file=sys.stderr)
            failed.append(f)
            continue
        _warn("infer", anim)
        anim.save(out, args.format)
        print(f"{f} -> {out}: {anim.duration:.2f} s, {anim.n_frames} frames, "
              f"{key_count(anim.keys)} keys")
    if failed:
        print(f"visemenet infer: {len(failed)} of {len(pairs)} files failed, "
              f"{len(pairs) - len(failed)} written", file=sys.stderr)
        return 2
    return 0


def cmd_align(args) -> int:
    from . import pipeline
    from .audio import AudioError
    text = args.text
    inputs = [args.audio] + ([args.text_file] if args.text_file else [])
    fmt = args.format or ("csv" if args.out.lower().endswith(".csv") else "json")
    safe_io.check_output(args.out, inputs)
    if args.text_file:
        if not os.path.isfile(args.text_file):
            raise ValueError(f"{args.text_file}: file not found (or not a regular file)")
        try:
            with open(args.text_file, encoding="utf-8") as fh:
                text = fh.read()
        except UnicodeDecodeError:
            raise ValueError(f"{args.text_file}: not UTF-8 text; save the transcript as UTF-8") from None
    if not text or not text.strip():
        raise ValueError(f"{args.text_file or '--text'}: the transcript is empty")
    anim = pipeline.animate_transcript(args.audio, text)
    _warn("align", anim)
    anim.save(args.out, fmt)
    print(f"{args.audio} -> {args.out}: {anim.duration:.2f} s, "
          f"{len(anim.meta.get('phones', []))} phones aligned")
    return 0


def cmd_eval(args) -> int:
    from . import evaluate
    if args.json_out:
        safe_io.check_output(args.json_out, evaluate.input_files(args.pred, args.truth))
    overall, rows = evaluate.evaluate_paths(args.pred, args.truth)
    print(evaluate.format_table(overall, f"{args.pred} vs {args.truth} ({len(rows)} clips)"))
    if args.json_out:
        evaluate.write_json(overall, rows, args.json_out)
    return 0
