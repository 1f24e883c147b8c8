"""bench/real_dev.py's command line: a method it does not know is refused in one line (exit 2)
before any audio is read, not after the first utterance with a traceback."""
import os
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_unknown_method_is_one_line_naming_the_known_ones(tmp_path):
    labels = tmp_path / "labels"
    labels.mkdir()
    (labels / "labels.jsonl").write_text("")
    r = subprocess.run([sys.executable, os.path.join(ROOT, "bench", "real_dev.py"), "--methods",
                        "network,asr_baseline", "--labels", str(labels)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    last = r.stderr.strip().splitlines()[-1]
    assert "--methods: unknown asr_baseline; known: network," in last and "recognised" in last
