"""Peak memory of `visemenet infer` end to end on a long clip (issue 15: a one-hour clip under 1 GB).

    .venv/bin/python bench/memory.py                 # one hour (docs/reliability.md's figures)
    .venv/bin/python bench/memory.py --minutes 10    # a shorter clip, same measurement

The clip is examples/hello.wav repeated with sox into a temp folder (`sox hello.wav long.wav repeat
N`), then `/usr/bin/time -v .venv/bin/visemenet infer long.wav -o out.json` runs it in a fresh
process; its "Maximum resident set size" is the peak RSS of the whole command (audio, features,
engine, post-processing, keys, the JSON writer). Prints the clip length, the peak, the wall time and
the goal; exits 1 when the peak is over --goal-mb. MB here is kB / 1024 as `time -v` reports it.
"""
import argparse
import math
import os
import re
import shutil
import subprocess
import sys
import tempfile
from typing import Dict

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
HELLO = os.path.join(ROOT, "examples", "hello.wav")
VISEMENET = os.path.join(ROOT, ".venv", "bin", "visemenet")


def parse_time_v(stderr: str) -> Dict[str, float]:
    """`/usr/bin/time -v`'s report -> {"peak_mb": ..., "wall_s": ..., "user_s": ..., "sys_s": ...}."""
    def field(name: str) -> str:
        m = re.search(rf"^\s*{re.escape(name)}: (.+)$", stderr, re.M)
        if not m:
            raise ValueError(f"no {name!r} in the /usr/bin/time -v report")
        return m.group(1).strip()
    wall = 0.0
    for part in field("Elapsed (wall clock) time (h:mm:ss or m:ss)").split(":"):
        wall = wall * 60 + float(part)
    return {"peak_mb": int(field("Maximum resident set size (kbytes)")) / 1024, "wall_s": wall,
            "user_s": float(field("User time (seconds)")), "sys_s": float(field("System time (seconds)"))}


def make_clip(src: str, minutes: float, out: str) -> float:
    """src repeated (sox ... repeat N) to at least `minutes`; returns the clip's length in s."""
    import soundfile as sf
    one = sf.info(src).duration
    copies = max(1, math.ceil(minutes * 60 / one))
    cmd = ["sox", src, out] + (["repeat", str(copies - 1)] if copies > 1 else [])
    subprocess.run(cmd, check=True)
    return sf.info(out).duration


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--minutes", type=float, default=60.0, help="clip length (default 60)")
    p.add_argument("--audio", default=HELLO, help="the recording to repeat (default examples/hello.wav)")
    p.add_argument("--visemenet", default=VISEMENET, help="the CLI to measure (default .venv/bin/visemenet)")
    p.add_argument("--model", help="a model file (default: the packaged model)")
    p.add_argument("--goal-mb", type=float, default=1000.0, help="the peak RSS goal (default 1000)")
    args = p.parse_args(argv)
    if not args.minutes > 0:
        p.error("--minutes must be > 0")
    for tool in ("sox", "/usr/bin/time"):
        if not shutil.which(tool):
            p.error(f"{tool} is needed (apt-get install sox time)")
    with tempfile.TemporaryDirectory(prefix="visemenet-memory-") as tmp:
        wav, out = os.path.join(tmp, "long.wav"), os.path.join(tmp, "out.json")
        seconds = make_clip(args.audio, args.minutes, wav)
        cmd = ["/usr/bin/time", "-v", args.visemenet, "infer", wav, "-o", out]
        if args.model:
            cmd += ["--model", args.model]
        r = subprocess.run(cmd, capture_output=True, text=True)
        if r.returncode != 0 or not os.path.isfile(out):
            print(r.stderr, file=sys.stderr)
            print(f"memory: visemenet infer failed (exit {r.returncode})", file=sys.stderr)
            return 2
        t = parse_time_v(r.stderr)
        json_mb = os.path.getsize(out) / 2 ** 20
    ok = t["peak_mb"] < args.goal_mb
    print(f"clip: {seconds:.1f} s ({seconds / 60:.1f} min) of {os.path.basename(args.audio)} repeated")
    print(f"visemenet infer -> {json_mb:.1f} MB of JSON: peak RSS {t['peak_mb']:.0f} MB, "
          f"wall {t['wall_s']:.1f} s (user {t['user_s']:.1f} s, sys {t['sys_s']:.1f} s)")
    print(f"goal: peak < {args.goal_mb:.0f} MB: {'met' if ok else 'NOT met'}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
