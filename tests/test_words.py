"""The documentation speaks of the software alone: no words about how it was built (numbered
working periods, "this machine", "the issue", reviewers) in the README, the changelog, the
documents under docs/ and the models' READMEs; figures say the hardware and the version."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
WORDS = re.compile(
    r"\bsessions?\b|\bthis machine\b|\bthe issue\b|\breviewers?\b|\bworking periods?\b",
    re.IGNORECASE,
)


def _documents() -> list[Path]:
    docs = [ROOT / "README.md", ROOT / "CHANGELOG.md"]
    docs += sorted((ROOT / "docs").rglob("*.md"))
    docs += sorted((ROOT / "src" / "uamkit" / "assets").rglob("*.md"))
    return [p for p in docs if p.is_file()]


def test_the_documents_speak_of_the_software_alone() -> None:
    found = [
        f"{p.relative_to(ROOT)}:{k}: {m.group(0)!r}"
        for p in _documents()
        for k, line in enumerate(p.read_text().splitlines(), 1)
        for m in WORDS.finditer(line)
    ]
    assert found == []


def test_the_check_finds_what_it_looks_for() -> None:
    for text in ("measured in session 9", "as this machine gives", "the issue asks", "a reviewer"):
        assert WORDS.search(text), text
    assert not WORDS.search("the sessionless loop; a Dask cluster; an issue tracker's word")
