"""The project speaks of the software alone: no words about how it was built (numbered
working periods, "this machine", "the issue", reviewers) and no citations of files outside it,
in the README, the changelog, the documents under docs/, the models' READMEs, the code, the
tests, the examples and the build files; figures say the hardware and the version."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
WORDS = re.compile(
    r"\bsessions?\b|\bthis (?:[\w-]+ ){0,2}machine\b|\bthe issue\b|\breviewers?\b"
    r"|\bworking periods?\b|\bREFERENCE\.md\b",
    re.IGNORECASE,
)
# what the words may also name: pytest's fixture scope
ALLOWED = re.compile(r"scope=\"session\"")
TEXT = {".md", ".py", ".toml", ".yml", ".yaml", ".cfg", ".txt", ".sh", ".html", ".j2"}


def _documents() -> list[Path]:
    docs = [ROOT / "README.md", ROOT / "CHANGELOG.md", ROOT / "Makefile", ROOT / ".ci" / "run"]
    docs += [ROOT / "pyproject.toml", ROOT / "mkdocs.yml"]
    for folder in ("docs", "src", "tests", "examples"):
        docs += sorted(p for p in (ROOT / folder).rglob("*") if p.suffix in TEXT)
    return [p for p in docs if p.is_file() and p != Path(__file__).resolve()]


def test_the_documents_speak_of_the_software_alone() -> None:
    found = [
        f"{p.relative_to(ROOT)}:{k}: {m.group(0)!r}"
        for p in _documents()
        for k, line in enumerate(p.read_text(errors="replace").splitlines(), 1)
        for m in WORDS.finditer(ALLOWED.sub("", line))
    ]
    assert found == []


def test_the_check_finds_what_it_looks_for() -> None:
    for text in (
        "measured in session 9",
        "as this machine gives",
        "on this 2-core machine",
        "the issue asks",
        "a reviewer",
        "see REFERENCE.md",
    ):
        assert WORDS.search(text), text
    assert not WORDS.search("the sessionless loop; a Dask cluster; an issue tracker's word")
    assert not WORDS.search(ALLOWED.sub("", '@pytest.fixture(scope="session")'))
    assert any(p.suffix == ".py" and "src" in p.parts for p in _documents())
