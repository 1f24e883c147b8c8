"""bench/closure_bias.py: each truth phone's frames land in its kind's column, no frame twice, and
a folder or split that does not exist is one line with exit 2."""
import json
import os
import subprocess
import sys

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "bench"))
import closure_bias  # noqa: E402

from visemenet_core import pipeline  # noqa: E402
import soundfile as sf  # noqa: E402

TINY = os.path.join(ROOT, "tests", "fixtures", "tiny_model.json")
# SIL 0-0.2 | M 0.2-0.3 | AA 0.3-0.6 | T 0.6-0.7 | F 0.7-0.8 | SIL 0.8-1.0
PHONES = [["SIL", 0.0, 0.2], ["M", 0.2, 0.3], ["AA1", 0.3, 0.6], ["T", 0.6, 0.7], ["F", 0.7, 0.8],
          ["SIL", 0.8, 1.0]]


def _labels(tmp_path):
    sr = 16000
    t = np.arange(sr) / sr
    x = (0.1 * np.sin(2 * np.pi * 180 * t) * ((t > 0.2) & (t < 0.8))).astype(np.float32)
    wav = tmp_path / "a.wav"
    sf.write(str(wav), x, sr)
    line = {"file": "a.wav", "path": str(wav), "speaker": "S1", "language": "en", "split": "realspeech_dev",
            "route": "transcript", "phones": PHONES, "gold_phones": PHONES}
    (tmp_path / "labels.jsonl").write_text(json.dumps(line) + "\n")
    return str(tmp_path)


def test_each_phone_s_frames_count_once_under_its_kind(tmp_path):
    eng = pipeline.get_engine(TINY)
    got = {}
    for name, kind, p in closure_bias.label_frames(eng, _labels(tmp_path), "realspeech_dev", 1):
        assert name == os.path.basename(str(tmp_path)) + ": S1"
        got[kind] = got.get(kind, 0) + len(p)
        assert np.all((p >= 0) & (p <= 1))
    assert got == {"MBP": 10, "vowel": 30, "LNTD": 10, "FV": 10}     # 10 ms frames; silence left out
    rows = {n for n, _, _ in closure_bias.label_frames(eng, str(tmp_path), "realspeech_dev", 1, "language")}
    assert rows == {os.path.basename(str(tmp_path)) + ": en"}
    row = closure_bias.table([closure_bias.Voice("S1", {"vowel": [0.2, 0.6, 0.7]})]).splitlines()[-1]
    assert row == "| S1 | 0.60 / 0.67 (3) | - | - | - |"


def test_a_missing_folder_or_split_is_one_line(tmp_path):
    script = os.path.join(ROOT, "bench", "closure_bias.py")
    for args, want in ((["--labels", str(tmp_path / "none")], "no such folder"),
                       (["--corpus", str(tmp_path) + ":nosuch"], "unknown split 'nosuch'")):
        r = subprocess.run([sys.executable, script, "--model", TINY, *args], capture_output=True,
                           text=True, timeout=120)
        assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
        assert want in r.stderr.strip().splitlines()[-1]
