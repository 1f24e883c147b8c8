"""`visemenet align` on a real recording (Debian's asterisk prompts, CC BY-SA 3.0)."""
import json
import os
import subprocess
import sys

import numpy as np
import pytest

WAV = "/usr/share/asterisk/sounds/en/pbx-invalidpark.wav"
TEXT = "I am sorry, there is no call parked on that extension. Please try again."


def run(*args):
    return subprocess.run([sys.executable, "-m", "visemenet_core", *args], capture_output=True,
                          text=True, timeout=300)


@pytest.mark.skipif(not os.path.exists(WAV), reason="asterisk-core-sounds-en-wav not installed")
def test_mbp_closures_fall_inside_the_aligned_bilabials(tmp_path):
    out = tmp_path / "a.json"
    r = run("align", WAV, "--text", TEXT, "-o", str(out))
    assert r.returncode == 0, r.stderr
    d = json.loads(out.read_text())
    assert d["schema"] == "visemenet.animation/1" and d["source"] == "pbx-invalidpark.wav"
    phones = d["meta"]["phones"]
    bilabial = [(s, e) for p, s, e in phones if p in ("M", "B", "P")]
    assert len(bilabial) >= 3                       # am, parked, please
    mbp = np.asarray(d["dense"])[:, d["channels"].index("MBP")]
    closed = np.flatnonzero(mbp >= 0.999) / 100.0
    assert len(closed) > 0
    for t in closed:                                # every full closure lies in an M/B/P ...
        assert any(s - 0.011 <= t <= e + 0.011 for s, e in bilabial), t
    for s, e in bilabial:                           # ... and every M/B/P closes fully
        assert any(s - 0.011 <= t <= e + 0.011 for t in closed), (s, e)
    assert d["keys"] and all(k in d["channels"] for k in d["keys"])


@pytest.mark.skipif(not os.path.exists(WAV), reason="asterisk-core-sounds-en-wav not installed")
def test_failed_alignment_is_a_clear_error_and_writes_nothing(tmp_path):
    out = tmp_path / "a.json"
    r = run("align", WAV, "--text", "zebra quantum xylophone marmalade jubilee harmonica "
            "fishbone quixotic brouhaha " * 3, "-o", str(out))
    assert r.returncode != 0 and "Traceback" not in r.stderr
    assert "align" in r.stderr.lower()
    assert not out.exists()
