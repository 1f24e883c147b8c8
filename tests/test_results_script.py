"""scripts/results.py rewrites only docs/results.md's generated end: the hand-written rounds above
its marker line survive a regeneration, and a page without the marker is refused, untouched."""
import json
import os
import shutil
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "scripts"))
from results import MARKER  # noqa: E402


def _tree(tmp_path, page: str):
    """A copy of the script in a repo-shaped folder (it writes under its own root's docs/)."""
    (tmp_path / "scripts").mkdir()
    (tmp_path / "docs").mkdir()
    shutil.copy(os.path.join(ROOT, "scripts", "results.py"), tmp_path / "scripts")
    os.symlink(os.path.join(ROOT, "visemenet_core"), tmp_path / "visemenet_core")
    run = tmp_path / "runs" / "m1"
    run.mkdir(parents=True)
    split = {"precision": 0.7, "recall": 0.8, "curve_difference": 0.2, "group_accuracy": 0.7,
             "utterances": 5}
    (run / "eval.json").write_text(json.dumps({"test_voices": split}))
    (run / "model.json").write_text(json.dumps({"training": {"wall_minutes": 12.5}}))
    (tmp_path / "docs" / "results.md").write_text(page)
    return run


def _run(tmp_path, run):
    return subprocess.run([sys.executable, str(tmp_path / "scripts" / "results.py"), "--main", str(run),
                           "--previous", ""], capture_output=True, text=True)


def test_the_hand_written_part_survives_and_the_generated_end_is_replaced(tmp_path):
    hand = "# Results\n\nRound 12 by hand: 0.912.\n\n"
    run = _tree(tmp_path, hand + MARKER + "\n## old generated tables\n| stale | 1 |\n")
    r = _run(tmp_path, run)
    assert r.returncode == 0, r.stderr
    page = (tmp_path / "docs" / "results.md").read_text()
    assert page.startswith(hand + MARKER + "\n")
    assert page.count(MARKER) == 1 and "stale" not in page
    assert "| **m1** (12.5 min) | 70.0 | 80.0 | 20.0 | 70.0 | 5 |" in page
    assert sorted(os.listdir(tmp_path / "docs")) == ["results.json", "results.md"]   # no temp left


def test_a_page_without_the_marker_is_refused_and_left_as_it_was(tmp_path):
    page = "# Results\n\nRound 12 by hand.\n"
    run = _tree(tmp_path, page)
    r = _run(tmp_path, run)
    assert r.returncode == 2 and "missing" in r.stderr and "Traceback" not in r.stderr
    assert (tmp_path / "docs" / "results.md").read_text() == page
    assert not (tmp_path / "docs" / "results.json").exists()


def test_the_shipped_page_has_the_marker_once():
    with open(os.path.join(ROOT, "docs", "results.md"), encoding="utf-8") as f:
        assert f.read().count(MARKER) == 1
