"""safe_io: outputs are all or nothing, and refused before any work when they cannot be written."""
import os
import shutil
import signal
import subprocess
import sys
import time

import pytest

from visemenet_core import safe_io
from visemenet_core.safe_io import OutputError


def test_failed_write_keeps_the_old_output_and_leaves_no_temp(tmp_path):
    p = tmp_path / "out.json"
    p.write_text("old")
    with pytest.raises(RuntimeError):
        with safe_io.atomic_write(p) as f:
            f.write("half of the new")
            raise RuntimeError("writer failed")
    assert p.read_text() == "old"
    assert os.listdir(tmp_path) == ["out.json"]
    safe_io.write_text(p, "new")
    assert p.read_text() == "new" and os.listdir(tmp_path) == ["out.json"]


def test_new_output_gets_the_usual_mode(tmp_path):
    p = tmp_path / "new.txt"
    safe_io.write_text(p, "x")
    umask = os.umask(0)
    os.umask(umask)
    assert (p.stat().st_mode & 0o777) == (0o666 & ~umask)


def test_refusals_name_the_file(tmp_path):
    inp = tmp_path / "a.wav"
    inp.write_bytes(b"RIFF")
    (tmp_path / "file").write_text("")
    cases = [
        (inp, "is also an input"),
        (tmp_path, "is a folder"),
        (tmp_path / "file" / "x.json", "is a file, not a folder"),
        (tmp_path / "missing" / "x.json", "does not exist"),
    ]
    for path, msg in cases:
        with pytest.raises(OutputError) as ei:
            safe_io.check_output(path, [inp])
        assert str(path) in str(ei.value) and msg in str(ei.value)
    with pytest.raises(OutputError, match="is a file, not a folder"):
        safe_io.check_out_dir(tmp_path / "file")
    assert inp.read_bytes() == b"RIFF"


def test_write_under_a_file_is_one_error(tmp_path):
    (tmp_path / "file").write_text("keep")
    with pytest.raises(OutputError) as ei:
        safe_io.write_text(tmp_path / "file" / "x.json", "x")
    assert "x.json: cannot write" in str(ei.value) and "not a folder" in str(ei.value)
    assert (tmp_path / "file").read_text() == "keep"


def test_kill_9_during_a_write_leaves_the_old_output(tmp_path):
    p = tmp_path / "out.json"
    p.write_text("old output")
    code = ("import sys, time; from visemenet_core import safe_io\n"
            "with safe_io.atomic_write(sys.argv[1]) as f:\n"
            "    f.write('partial'); f.flush(); print('writing', flush=True); time.sleep(60)\n")
    proc = subprocess.Popen([sys.executable, "-c", code, str(p)], stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "writing"
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert p.read_text() == "old output"
    # what kill -9 can leave is the hidden temp file beside it, never a half-written out.json
    assert all(n == "out.json" or (n.startswith(".out.json.") and n.endswith(".tmp"))
               for n in os.listdir(tmp_path))


def _tiny_tmpfs(tmp_path):
    if os.geteuid() != 0 or not shutil.which("mount"):
        pytest.skip("a full disk needs a tiny tmpfs, which only root can mount")
    mnt = tmp_path / "tiny"
    mnt.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(mnt)],
                       capture_output=True, text=True)
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here ({r.stderr.strip()})")
    return mnt


def test_disk_full_keeps_the_old_output(tmp_path):
    mnt = _tiny_tmpfs(tmp_path)
    try:
        p = mnt / "out.json"
        safe_io.write_text(p, "good old output")
        with pytest.raises(OutputError) as ei:
            safe_io.write_text(p, "x" * (1 << 20))
        assert str(p) in str(ei.value) and "disk is full" in str(ei.value)
        assert "unchanged" in str(ei.value)
        assert p.read_text() == "good old output" and os.listdir(mnt) == ["out.json"]
        # the CLI: a 5.9 s clip as CSV (~130 KB) onto the 64 KiB disk: one line, exit 2,
        # the earlier output and the input intact
        wav = os.path.join(os.path.dirname(__file__), "..", "examples", "hello.wav")
        before = open(wav, "rb").read()
        q = mnt / "hello.csv"
        safe_io.write_text(q, "earlier csv")
        r = subprocess.run([sys.executable, "-m", "visemenet_core", "infer", wav, "-o", str(q),
                            "--format", "csv"], capture_output=True, text=True, timeout=300)
        assert r.returncode == 2, r.stderr
        assert r.stderr.strip().count("\n") == 0 and "Traceback" not in r.stderr
        assert f"{q}: cannot write (the disk is full" in r.stderr
        assert q.read_text() == "earlier csv" and open(wav, "rb").read() == before
        assert sorted(os.listdir(mnt)) == ["hello.csv", "out.json"]
    finally:
        subprocess.run(["umount", str(mnt)])
