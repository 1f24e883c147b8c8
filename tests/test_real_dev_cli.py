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


def test_a_bad_channel_is_one_line_naming_the_channels(tmp_path):
    labels = tmp_path / "labels"
    labels.mkdir()
    (labels / "labels.jsonl").write_text("")
    for arg, want in (("radio", "use one of telephone, mulaw, lowpass:HZ"),
                      ("lowpass:bright", "e.g. lowpass:4000"), ("lowpass:9000", "100-7999 Hz"),
                      ("telephone:8000", "only lowpass takes a value")):
        r = subprocess.run([sys.executable, os.path.join(ROOT, "bench", "real_dev.py"), "--channel", arg,
                            "--labels", str(labels)], capture_output=True, text=True, timeout=120)
        assert r.returncode == 2 and "Traceback" not in r.stderr
        assert want in r.stderr.strip().splitlines()[-1]


def test_the_channels_cut_the_band_they_name():
    """telephone keeps 300-3400 Hz and drops 5 kHz; lowpass:2000 keeps 1 kHz and drops 4 kHz;
    every channel keeps the length (the phone times stay those of the truth)."""
    import numpy as np
    rd = _real_dev()
    t = np.arange(16000) / 16000.0
    tone = lambda hz: (0.1 * np.sin(2 * np.pi * hz * t)).astype(np.float32)
    level = lambda y: float(np.sqrt(np.mean(y[2000:-2000].astype(np.float64) ** 2)))
    tel = rd.parse_channel("telephone")
    assert len(rd.with_channel(tone(1000), tel)) == 16000
    assert level(rd.with_channel(tone(1000), tel)) > 0.5 * level(tone(1000))
    assert level(rd.with_channel(tone(5000), tel)) < 0.01 * level(tone(5000))
    mulaw = rd.with_channel(tone(1000), rd.parse_channel("mulaw"))
    assert level(mulaw) > 0.5 * level(tone(1000))
    assert not np.array_equal(mulaw, rd.with_channel(tone(1000), tel))    # the codec's quantisation
    lp = rd.parse_channel("lowpass:2000")
    assert lp == rd.Channel("lowpass", 2000.0)
    assert level(rd.with_channel(tone(1000), lp)) > 0.9 * level(tone(1000))
    assert level(rd.with_channel(tone(4000), lp)) < 0.01 * level(tone(4000))


def test_bad_subset_options_are_one_line(tmp_path):
    """--every 0, a speaker the labels do not hold, --per-phone without the network: exit 2, one
    line naming the problem (the speakers it knows, for the second)."""
    import json
    labels = tmp_path / "labels"
    labels.mkdir()
    line = {"speaker": "VCTK-p999", "split": "realspeech_dev", "file": "x.flac", "phones": []}
    (labels / "labels.jsonl").write_text(json.dumps(line) + "\n")
    for args, want in ((["--every", "0"], "--every 0: give a whole number >= 1"),
                       (["--speaker", "JFK"], "known: VCTK-p999"),
                       (["--per-phone", "--methods", "transcript"], "keep 'network' in --methods")):
        r = subprocess.run([sys.executable, os.path.join(ROOT, "bench", "real_dev.py"), "--labels",
                            str(labels)] + args, capture_output=True, text=True, timeout=120)
        assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
        assert want in r.stderr.strip().splitlines()[-1]


def test_phone_table_counts_frames_shares_and_what_they_show():
    from collections import Counter
    rd = _real_dev()
    counts = Counter({("T", "MBP", False): 6, ("T", "LNTD", True): 3, ("T", "Schwa", True): 1,
                      ("AO", "Oh", True): 2, ("AO", "Ah", False): 2})
    rows = rd.phone_table(counts, top=2).splitlines()
    assert rows[2] == "| T | 10 | 0.40 | MBP 6, LNTD 3 |"
    assert rows[3] == "| AO | 4 | 0.50 | Oh 2, Ah 2 |"


def test_text_overlap_splits_a_speaker_by_the_texts_another_voice_trained_on(tmp_path):
    import json
    rd = _real_dev()
    train = tmp_path / "second_voice"
    train.mkdir()
    rows = [  # a kept prompt, a prompt whose text did not fit its audio (no phones), a dev line
        {"file": "m/a.wav", "speaker": "M", "split": "realspeech_train", "route": "espeak_dtw",
         "text": "premere uno ", "phones": [["p", 0.0, 0.1]], "gold_phones": []},
        {"file": "m/b.wav", "speaker": "M", "split": "realspeech_train", "route": "espeak_dtw",
         "text": "premere due", "phones": [], "gold_phones": [], "error": "text does not fit"},
        {"file": "m/c.wav", "speaker": "M", "split": "realspeech_dev", "route": "espeak_dtw",
         "text": "premere tre", "phones": [["p", 0.0, 0.1]], "gold_phones": []}]
    (train / "labels.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    dev = [{"file": f"c/{i}.wav", "speaker": "C", "text": t, "phones": [["p", 0.0, 0.1]]}
           for i, t in enumerate(("premere uno", "premere due", "premere tre"))]
    got = [ln["speaker"] for ln in rd.by_text_overlap(dev, str(train))]
    assert got == ["C" + rd.TRAINED_TEXT, "C" + rd.OTHER_TEXT, "C" + rd.OTHER_TEXT]
    assert [ln["speaker"] for ln in dev] == ["C", "C", "C"]      # the caller's lines untouched
