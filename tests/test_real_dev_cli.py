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


def test_a_bad_noise_is_one_line_naming_the_kinds(tmp_path):
    labels = tmp_path / "labels"
    labels.mkdir()
    (labels / "labels.jsonl").write_text("")
    for arg, want in (("fan:20", "kind must be one of white, pink"), ("white:loud", "e.g. white:20")):
        r = subprocess.run([sys.executable, os.path.join(ROOT, "bench", "real_dev.py"), "--noise", arg,
                            "--labels", str(labels)], capture_output=True, text=True, timeout=120)
        assert r.returncode == 2 and "Traceback" not in r.stderr
        assert want in r.stderr.strip().splitlines()[-1]


def _real_dev():
    import importlib.util
    spec = importlib.util.spec_from_file_location("real_dev", os.path.join(ROOT, "bench", "real_dev.py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_noise_lands_at_the_asked_snr_and_repeats_per_file():
    import numpy as np
    from visemenet_core.training.corpus import augment
    rd = _real_dev()
    t = np.arange(32000) / 16000.0
    # a 2 s "utterance": a 0.5 s pause, then a 150 Hz buzz with its harmonics
    x = np.where(t > 0.5, 0.1 * np.sign(np.sin(2 * np.pi * 150 * t)), 0.0).astype(np.float32)
    for kind, snr in (("white", 20.0), ("pink", 10.0)):
        y = rd.with_noise(x, rd.parse_noise(f"{kind}:{snr:g}"), "a/b.flac")
        added = (y - x).astype(np.float64)
        got = 20 * np.log10(augment.active_rms(x) / np.sqrt(np.mean(added ** 2)))
        assert abs(got - snr) < 0.2, (kind, got)
        assert np.array_equal(y, rd.with_noise(x, rd.Noise(kind, snr), "a/b.flac"))
        assert not np.array_equal(y, rd.with_noise(x, rd.Noise(kind, snr), "a/c.flac"))
