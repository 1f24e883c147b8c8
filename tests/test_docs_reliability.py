"""docs/reliability.md's figures add up and name tests that exist (issue 15)."""
import os
import re

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DOC = open(os.path.join(ROOT, "docs", "reliability.md"), encoding="utf-8").read()


def _lead(cell: str) -> int:
    m = re.match(r"\**(\d+)", cell.strip())
    return int(m.group(1)) if m else 0


def test_figures_add_up_and_name_existing_tests():
    section = DOC.split("## The figures", 1)[1].split("\n## ", 1)[0]
    rows = [[c.strip() for c in line.strip().strip("|").split("|")]
            for line in section.splitlines() if line.startswith("| ") and "---" not in line][1:]
    *files, total = rows
    sums = [0, 0, 0, 0, 0]
    for name, inputs, clear, handled, kept in files:
        path = os.path.join(ROOT, name if "/" in name else os.path.join("tests", name)) + ".py"
        assert os.path.isfile(path), name
        extra = 1 if "+ 1 bug" in clear else 0
        assert _lead(inputs) == _lead(clear) + extra + _lead(handled) + _lead(kept), name
        fuzz = re.search(r"\+ (\d+) fuzz", inputs)
        if fuzz:                                   # the fuzz loop's count, as in the test file
            assert f"range({fuzz.group(1)})" in open(path).read(), name
        for i, v in enumerate((_lead(inputs), _lead(clear), _lead(handled), _lead(kept),
                               int(fuzz.group(1)) if fuzz else 0)):
            sums[i] += v
    assert total[0] == "**all**"
    assert [_lead(total[1]), _lead(total[2]), _lead(total[3]), _lead(total[4])] == sums[:4]
    assert f"+ {sums[4]} fuzz" in total[1]
    assert "**Tracebacks: 0.**" in section and "**Data-loss cases: 0**" in section
    for name in set(re.findall(r"\btest_\w+", DOC.split("## The figures")[0])):   # the table above
        assert os.path.isfile(os.path.join(ROOT, "tests", name + ".py")), name
