"""Audio input: formats, rates, channels, the resampler's stop band, and every bad-input case."""
import os

import numpy as np
import pytest
import soundfile as sf

from visemenet_core import audio
from visemenet_core.audio import AudioError
from conftest import tone


@pytest.mark.parametrize("fmt,ext,subtype", [("WAV", "wav", "PCM_16"), ("FLAC", "flac", "PCM_16"),
                                             ("OGG", "ogg", "VORBIS"), ("MP3", "mp3", "MPEG_LAYER_III")])
def test_reads_each_format_to_16k_mono(tmp_path, fmt, ext, subtype):
    x = tone(440, 44100, 1.0)
    stereo = np.stack([x, 0.5 * x], axis=1)
    p = tmp_path / f"a.{ext}"
    sf.write(p, stereo, 44100, format=fmt, subtype=subtype)
    a = audio.load(p)
    assert a.rate == 16000 and a.samples.dtype == np.float32 and a.samples.ndim == 1
    assert a.source == f"a.{ext}" and a.source_rate == 44100
    assert abs(a.duration - 1.0) < 0.06          # mp3 adds encoder padding
    # the 440 Hz tone survives at the mixed-down level (0.75 * 0.5 amplitude)
    rms = np.sqrt(np.mean(a.samples[2000:12000] ** 2))
    assert abs(rms - 0.375 / np.sqrt(2)) < 0.03


@pytest.mark.parametrize("rate", [8000, 11025, 22050, 32000, 48000, 96000])
def test_any_rate_from_8k(tmp_path, rate):
    p = tmp_path / "r.wav"
    sf.write(p, tone(300, rate, 0.5), rate)
    a = audio.load(p)
    assert a.rate == 16000 and abs(len(a.samples) - 8000) <= 2
    # the tone itself: still 300 Hz (a wrong rate ratio moves it) at its level (0.5 peak: rms
    # 0.354; PCM_16 and the resampler's pass band cost far less than 0.01)
    y = a.samples[800:-800].astype(np.float64)
    spec = np.abs(np.fft.rfft(y * np.hanning(len(y)), 16 * len(y)))
    peak_hz = np.argmax(spec) * 16000 / (16 * len(y))
    assert abs(peak_hz - 300) < 1.0, peak_hz
    assert abs(np.sqrt(np.mean(y ** 2)) - 0.5 / np.sqrt(2)) < 0.01


def test_resampler_stop_band():
    """A 10 kHz tone at 48 kHz lies above the 8 kHz Nyquist of 16 kHz: it must be removed, not
    aliased to 6 kHz. A 3 kHz tone must pass unchanged."""
    stop = audio.resample(tone(10000, 48000, 1.0), 48000, 16000)
    passed = audio.resample(tone(3000, 48000, 1.0), 48000, 16000)
    rms = lambda y: np.sqrt(np.mean(y[1000:-1000] ** 2))
    atten_db = 20 * np.log10(rms(stop) / rms(passed))
    assert atten_db < -90
    assert abs(rms(passed) - 0.5 / np.sqrt(2)) < 0.005


def test_array_input_with_channels_and_int():
    x = (tone(200, 22050, 0.5) * 32767).astype(np.int16)
    a = audio.from_array(np.stack([x, x], 1), 22050)
    assert a.rate == 16000 and a.source is None and abs(a.duration - 0.5) < 0.01
    assert np.abs(a.samples).max() < 1.0
    # int16 scaling pinned: full scale 32767 is 1.0 (the 0.5 tone keeps its 0.354 rms)
    assert abs(np.sqrt(np.mean(a.samples[1000:-1000] ** 2)) - 0.5 / np.sqrt(2)) < 0.005
    pcm = np.tile(np.array([32767, -32767, 16384, 0], np.int16), 2000)      # 0.5 s at 16 kHz
    b = audio.from_array(pcm, 16000)
    assert np.allclose(b.samples[:4], [1.0, -1.0, 16384 / 32767, 0.0], atol=1e-6)


def test_silence_is_not_an_error(tmp_path):
    p = tmp_path / "s.wav"
    sf.write(p, np.zeros(16000, np.float32), 16000)
    a = audio.load(p)
    assert np.all(a.samples == 0) and len(a.samples) == 16000


def _err(fn, *args):
    with pytest.raises(AudioError) as ei:
        fn(*args)
    return str(ei.value)


def test_missing_file(tmp_path):
    p = str(tmp_path / "nope.wav")
    msg = _err(audio.load, p)
    assert p in msg and "not found" in msg


def test_not_audio(tmp_path):
    p = tmp_path / "text.wav"
    p.write_text("this is not audio at all, just some text in a file " * 10)
    msg = _err(audio.load, p)
    assert str(p) in msg and "not a readable audio file" in msg


def test_corrupt_truncated(tmp_path):
    p = tmp_path / "cut.flac"
    sf.write(p, tone(300, 16000, 2.0), 16000, format="FLAC")
    data = p.read_bytes()
    p.write_bytes(data[:60])       # header cut in the middle
    msg = _err(audio.load, p)
    assert str(p) in msg and ("corrupt" in msg or "not a readable" in msg)


def test_empty_file_and_zero_samples(tmp_path):
    p = tmp_path / "empty.wav"
    p.write_bytes(b"")
    assert "zero length" in _err(audio.load, p)
    q = tmp_path / "zero.wav"
    sf.write(q, np.zeros(0, np.float32), 16000)
    assert "zero length" in _err(audio.load, q)
    assert "zero length" in _err(audio.from_array, np.zeros(0, np.float32), 16000)


def test_too_short(tmp_path):
    p = tmp_path / "short.wav"
    sf.write(p, np.zeros(300, np.float32), 16000)      # 18.75 ms < 25 ms
    msg = _err(audio.load, p)
    assert str(p) in msg and "too short" in msg and "25 ms" in msg


def test_nan_inf(tmp_path):
    x = tone(300, 16000, 0.5)
    x[100] = np.nan
    assert "NaN" in _err(audio.from_array, x, 16000)
    p = tmp_path / "inf.wav"
    x[100] = np.inf
    sf.write(p, x, 16000, subtype="FLOAT")
    msg = _err(audio.load, p)
    assert str(p) in msg and "NaN or infinite" in msg


def test_rate_below_8k(tmp_path):
    p = tmp_path / "low.wav"
    sf.write(p, tone(100, 6000, 0.5), 6000)
    msg = _err(audio.load, p)
    assert str(p) in msg and "below the minimum 8000 Hz" in msg
    assert "below the minimum" in _err(audio.from_array, tone(100, 4000), 4000)


def test_long_file_memory_is_bounded(tmp_path):
    """10 minutes of 48 kHz stereo: peak extra memory stays near the 16 kHz mono result."""
    import tracemalloc
    p = tmp_path / "long.wav"
    n = 48000 * 600
    with sf.SoundFile(p, "w", 48000, 2, subtype="PCM_16") as f:
        blk = np.stack([tone(220, 48000, 10.0, 0.3)] * 2, 1)
        for _ in range(n // len(blk)):
            f.write(blk)
    tracemalloc.start()
    a = audio.load(p)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    result = a.samples.nbytes                      # 38.4 MB
    assert peak < 2.5 * result + 20e6, (peak, result)   # the source would be 230 MB as float32


# --- honesty about what was read (issue 15) ---

def test_wav_header_claiming_more_data_warns_with_what_was_read(tmp_path):
    import struct
    p = tmp_path / "claims.wav"
    sf.write(p, tone(300, 16000, 2.0), 16000, subtype="PCM_16")
    b = bytearray(p.read_bytes())
    i = b.index(b"data")
    n = struct.unpack("<I", b[i + 4:i + 8])[0]
    b[i + 4:i + 8] = struct.pack("<I", 2 * n)          # the header now claims 4 s
    p.write_bytes(bytes(b))
    before = p.read_bytes()
    a = audio.load(p)
    assert abs(a.duration - 2.0) < 1e-3
    assert len(a.warnings) == 1 and str(p) in a.warnings[0]
    assert "declares 4.00 s" in a.warnings[0] and "holds 2.00 s" in a.warnings[0]
    assert p.read_bytes() == before
    q = tmp_path / "fine.wav"
    sf.write(q, tone(300, 16000, 1.0), 16000)
    assert audio.load(q).warnings == []


def test_inverted_stereo_falls_back_to_one_channel_with_a_warning(tmp_path):
    x = tone(300, 44100, 1.0)
    p = tmp_path / "inv.wav"
    sf.write(p, np.stack([x, -x], 1), 44100, subtype="FLOAT")
    a = audio.load(p)
    assert np.sqrt(np.mean(a.samples ** 2)) > 0.3            # the tone, not the silent mix
    assert len(a.warnings) == 1 and str(p) in a.warnings[0] and "cancel" in a.warnings[0]
    arr = audio.from_array(np.stack([x, -x], 1), 44100)
    assert "cancel" in arr.warnings[0] and np.sqrt(np.mean(arr.samples ** 2)) > 0.3
    # ordinary stereo (uncorrelated or equal channels) is mixed as before, without a warning
    noise = np.random.default_rng(0).normal(0, 0.1, (44100, 2)).astype(np.float32)
    q = tmp_path / "ok.wav"
    sf.write(q, noise, 44100, subtype="FLOAT")
    assert audio.load(q).warnings == []


def test_channel_picks_one_channel(tmp_path):
    left, right = tone(300, 16000, 0.5), np.zeros(8000, np.float32)
    p = tmp_path / "lr.wav"
    sf.write(p, np.stack([left, right], 1), 16000, subtype="FLOAT")
    assert np.allclose(audio.load(p, channel=0).samples, left, atol=1e-6)
    assert np.abs(audio.load(p, channel=1).samples).max() == 0
    msg = _err(audio.load, p, 2)
    assert str(p) in msg and "no channel 3" in msg


def test_fifo_and_device_are_not_regular_files(tmp_path):
    fifo = tmp_path / "pipe.wav"
    os.mkfifo(fifo)
    msg = _err(audio.load, fifo)                 # must not block on open, nor say "empty"
    assert str(fifo) in msg and "not a regular file" in msg
    if os.path.exists("/dev/null"):
        assert "not a regular file" in _err(audio.load, "/dev/null")


def test_numpy_resampler_matches_soxr_across_blocks():
    """resample_fft (the add-on's resampler: numpy only) against soxr HQ on 40 s of tones at
    44.1 kHz (three FFT blocks): the same length, within 2e-4 away from the clip's ends, the
    12 kHz tone above the new Nyquist removed; 8 kHz telephone audio up to 16 kHz keeps its tone."""
    import soxr
    from visemenet_core.audio import resample_fft
    t = np.arange(44100 * 40) / 44100
    x = (0.5 * np.sin(2 * np.pi * 440 * t) + 0.3 * np.sin(2 * np.pi * 3000 * t * (1 + t / 80))
         + 0.2 * np.sin(2 * np.pi * 12000 * t)).astype(np.float32)
    y, z = resample_fft(x, 44100, 16000), soxr.resample(x, 44100, 16000, quality="HQ")
    assert len(y) == len(z) == 640000
    assert np.abs(y[2000:-2000] - z[2000:-2000]).max() < 2e-4
    spec = np.abs(np.fft.rfft(y[:160000]))
    assert spec[int(12000 * 10) % 80000] < 1e-3 * spec[4400]       # 12 kHz folds to 4 kHz: gone
    tt = np.arange(8000 * 3) / 8000
    up = resample_fft(np.sin(2 * np.pi * 1000 * tt).astype(np.float32), 8000, 16000)
    ti = np.arange(len(up)) / 16000
    assert len(up) == 48000 and np.abs(up[100:-100] - np.sin(2 * np.pi * 1000 * ti[100:-100])).max() < 1e-3
