"""bench/memory.py: the one-hour memory bench, on a short clip (the same measurement)."""
import os
import re
import subprocess
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)
from bench import memory  # noqa: E402

TIME_V = """\tCommand being timed: "visemenet infer long.wav -o out.json"
\tUser time (seconds): 95.12
\tSystem time (seconds): 20.50
\tElapsed (wall clock) time (h:mm:ss or m:ss): 2:00.31
\tMaximum resident set size (kbytes): 794624
\tExit status: 0
"""


def test_parse_time_v():
    t = memory.parse_time_v(TIME_V)
    assert t == {"peak_mb": 776.0, "wall_s": pytest.approx(120.31), "user_s": 95.12, "sys_s": 20.5}
    assert memory.parse_time_v(TIME_V.replace("2:00.31", "1:02:03"))["wall_s"] == 3723
    with pytest.raises(ValueError, match="time -v report"):
        memory.parse_time_v("nothing here")


def _bench(*args):
    return subprocess.run([sys.executable, os.path.join(ROOT, "bench", "memory.py"), *args],
                          capture_output=True, text=True, timeout=300)


def test_bench_on_a_short_clip_reports_the_peak():
    r = _bench("--minutes", "0.25")
    assert r.returncode == 0, r.stderr
    clip = float(re.search(r"clip: ([\d.]+) s", r.stdout).group(1))
    assert 15 <= clip < 15 + 6                        # whole copies of hello.wav (5.9 s)
    peak = float(re.search(r"peak RSS (\d+) MB", r.stdout).group(1))
    assert 50 < peak < 1000 and "goal: peak < 1000 MB: met" in r.stdout
    r = _bench("--minutes", "0.1", "--goal-mb", "1")       # over the goal: exit 1, said so
    assert r.returncode == 1 and "NOT met" in r.stdout
