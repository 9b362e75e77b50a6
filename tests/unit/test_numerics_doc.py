"""Every numerical convention the code cites is in docs/numerics.md.

Docstrings and comments cite sections as ``numerics §x.y`` and quirks as ``Qn``; this checks
that each cited section is a heading of the document and each quirk a row of its table, and
that nothing cites the old out-of-repository specification.
"""

import re
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
DOC = ROOT / "docs" / "numerics.md"


def _sources() -> list[Path]:
    try:
        out = subprocess.run(["git", "ls-files", "model", "app", "tests", "benchmarks",
                              "scripts", "assets/networks", "README.md"], cwd=ROOT,
                             capture_output=True, text=True, check=True).stdout.split()
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout")
    return [ROOT / f for f in out if f.endswith((".py", ".md", ".csv")) and (ROOT / f).exists()]


def test_cited_sections_and_quirks_are_documented():
    text = DOC.read_text()
    sections = set(re.findall(r"^#{2,3} (\d+(?:\.\d+)?)\.? ", text, flags=re.M))
    quirks = set(re.findall(r"^\| (Q\d+) \|", text, flags=re.M))
    assert {"0", "1.2", "3.6", "4.7", "7.3", "10"} <= sections and len(quirks) == 29
    missing = []
    for path in _sources():
        body = path.read_text(errors="replace")
        for match in re.finditer(r"numerics §(\d+(?:\.\d+)*)((?:, §\d+(?:\.\d+)*)*)", body):
            for sec in [match.group(1)] + re.findall(r"§(\d+(?:\.\d+)*)", match.group(2)):
                if sec not in sections:
                    missing.append(f"{path.relative_to(ROOT)}: §{sec}")
        for q in re.findall(r"\b(Q\d+)b?\b", body):
            if q not in quirks and "Q" + q[1:] != "Q0":
                missing.append(f"{path.relative_to(ROOT)}: {q}")
    assert not missing, sorted(set(missing))


def test_no_citations_of_the_external_specification():
    stale = [str(p.relative_to(ROOT)) for p in _sources()
             if re.search(r"\bSPEC (?:\d|Q\d|section)", p.read_text(errors="replace"))]
    assert stale == [] or stale == ["tests/unit/test_numerics_doc.py"]
