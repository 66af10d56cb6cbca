"""The documentation works as written: the README's and the tutorials' blocks marked runnable
run (in a fresh folder, in order, page by page), the site builds with no warning, and its pages
draw in headless Chromium.

A block is marked by the comment line just above its fence::

    <!-- test: run -->
    <!-- test: run; "--trials 200" -> "--trials 2" -->     (shorter settings for the test)

Each ``"A" -> "B"`` replaces A by B in the block before it runs (A must be there). ``make demo``
and ``make test`` are the set-up and the suite the tests themselves run under: the README's
block of the two runs ``uamkit demo`` (what ``make demo`` runs once set up) in their place.
"""

from __future__ import annotations

import contextlib
import os
import re
import signal
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from browser import CHROMIUM, REASON, launch

ROOT = Path(__file__).resolve().parents[1]
PAGES = [
    ROOT / "README.md",
    ROOT / "docs" / "getting-started.md",
    *sorted((ROOT / "docs" / "tutorials").glob("*.md")),
]
MARK = re.compile(r"^<!-- test: run(?P<subs>(?:;\s*\"[^\"]*\"\s*->\s*\"[^\"]*\")*)\s*-->$")
SUB = re.compile(r"\"([^\"]*)\"\s*->\s*\"([^\"]*)\"")


@dataclass(frozen=True)
class Block:
    """A runnable block: its page, line, language and code (the substitutions made)."""

    page: Path
    line: int
    language: str
    code: str


def _name(page: Path) -> str:
    return str(page.relative_to(ROOT)) if page.is_relative_to(ROOT) else str(page)


def runnable_blocks(page: Path) -> list[Block]:
    """The blocks of ``page`` marked runnable, in order."""
    lines = page.read_text().splitlines()
    blocks = []
    for k, line in enumerate(lines):
        if not line.startswith("<!-- test:"):
            continue
        where = f"{_name(page)}:{k + 1}"
        mark = MARK.match(line)
        assert mark, f"{where}: not a runnable mark: {line}"
        fence = lines[k + 1] if k + 1 < len(lines) else ""
        assert fence in ("```bash", "```python"), f"{where}: a mark goes just above a fence"
        end = next(j for j in range(k + 2, len(lines)) if lines[j] == "```")
        code = "\n".join(lines[k + 2 : end]) + "\n"
        for old, new in SUB.findall(mark.group("subs")):
            assert old in code, f"{where}: {old!r} is not in the block"
            code = code.replace(old, new)
        blocks.append(Block(page, k + 1, fence.removeprefix("```"), code))
    return blocks


def _run(block: Block, cwd: Path) -> None:
    env = {
        **os.environ,
        "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}",
        "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"),
        "UAMKIT_CACHE": str(cwd / ".cache"),
    }
    if block.language == "bash":
        cmd = ["bash", "-euo", "pipefail", "-c", block.code]
    else:
        cmd = [sys.executable, "-c", block.code]
    proc = subprocess.Popen(
        cmd,
        cwd=cwd,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,  # its background processes go with it
    )
    try:
        out, _ = proc.communicate(timeout=900)
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
    where = f"{_name(block.page)}:{block.line}"
    assert proc.returncode == 0, f"{where} ({block.language}) exited {proc.returncode}:\n{out}"


@pytest.mark.slow
@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_the_runnable_blocks_run_as_written(page, tmp_path):
    blocks = runnable_blocks(page)
    assert blocks, f"{_name(page)} has no runnable block"
    for block in blocks:
        _run(block, tmp_path)


def test_the_marks_are_read_as_written(tmp_path):
    """A mark's substitutions apply; a mark away from a fence, or naming text the block does
    not have, is an error (so that a stale mark cannot pass unseen)."""
    page = tmp_path / "page.md"
    page.write_text('<!-- test: run; "200" -> "2" -->\n```bash\nrun --trials 200\n```\n')
    (block,) = runnable_blocks(page)
    assert (block.language, block.code, block.line) == ("bash", "run --trials 2\n", 1)
    page.write_text('<!-- test: run; "300" -> "2" -->\n```bash\nrun --trials 200\n```\n')
    with pytest.raises(AssertionError, match="'300' is not in the block"):
        runnable_blocks(page)
    page.write_text("<!-- test: run -->\n\n```bash\nrun\n```\n")
    with pytest.raises(AssertionError, match="just above a fence"):
        runnable_blocks(page)


def _site(tmp: Path) -> Path:
    site = tmp / "site"
    done = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(site)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=600,
        env={**os.environ, "NO_MKDOCS_2_WARNING": "1"},
    )
    assert done.returncode == 0, done.stdout + done.stderr
    warnings = [line for line in done.stderr.splitlines() if "WARNING" in line]
    assert warnings == [], warnings
    return site


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> Path:
    """The documentation site, built as `make docs` builds it (warnings as errors)."""
    return _site(tmp_path_factory.mktemp("docs"))


def test_the_site_builds_with_every_page(site):
    """No warning (strict); every page of the navigation is there, the reference pages list
    what the code defines, and the API reference has the docstrings."""
    for page in ("index", "getting-started/index", "reference/files/index", "changelog/index"):
        assert (site / f"{page}.html").is_file() or (site / page / "index.html").is_file()
    files = (site / "reference" / "files" / "index.html").read_text()
    assert "retreat" in files and "[[objects]]" in files and "[conditions]" in files
    api = (site / "reference" / "api" / "index.html").read_text()
    assert "Read and validate a scenario file" in api  # load_scenario's docstring
    changelog = (site / "changelog" / "index.html").read_text()
    assert "Unreleased" in changelog and "0.1.0" in changelog


def _non_blank(shot: Path) -> float:
    from PIL import Image

    with Image.open(shot) as im:
        img = np.asarray(im.convert("RGB"), dtype=float)
    background = np.median(img.reshape(-1, 3), axis=0)
    return float(np.mean(np.abs(img - background).sum(axis=2) > 60))


@pytest.mark.skipif(CHROMIUM is None, reason=REASON)
def test_the_site_draws_in_headless_chromium(site, tmp_path):
    """The front page and the scenario reference page, opened from disk, draw their text and
    pictures (screenshots kept in the test's folder), with no page error."""
    from playwright.sync_api import sync_playwright

    errors: list[str] = []
    pages = {"front": site / "index.html", "files": site / "reference" / "files" / "index.html"}
    with sync_playwright() as p:
        browser = launch(p, tmp_path / "profile", 1200, 900)
        try:
            for name, path in pages.items():
                page = browser.new_page()
                page.on("pageerror", lambda exc: errors.append(str(exc)))
                page.goto(path.as_uri())
                page.wait_for_selector("h1", timeout=20_000)
                page.wait_for_timeout(500)
                page.screenshot(path=str(tmp_path / f"{name}.png"))
                heading = page.inner_text("h1").replace("\u00b6", "").strip()
                assert heading == {"front": "uamkit", "files": "Files"}[name], heading
        finally:
            browser.close()
    assert not errors, errors
    for name in pages:
        drawn = _non_blank(tmp_path / f"{name}.png")
        assert drawn > 0.02, f"{name}: only {drawn:.2%} of the page differs from its background"


def test_the_gallery_shows_each_shipped_task():
    """docs/gallery.md (made by `make gallery`) shows the paper's three tasks, each with its
    keyframes, plot and replay, drawn (not blank), and says what made them."""
    sys.path.insert(0, str(ROOT / "examples"))
    try:
        import gallery
    finally:
        sys.path.pop(0)
    import uamkit

    page = (ROOT / "docs" / "gallery.md").read_text()
    assert f"uamkit {uamkit.__version__} at" in page and "cores)" in page
    for task in gallery.TASKS:
        assert f"## {task}" in page
        for file in ("keyframes.png", "dof.png", "replay.html"):
            assert f"gallery/{task}/{file}" in page, (task, file)
            assert (ROOT / "docs" / "gallery" / task / file).is_file(), (task, file)
        assert _non_blank(ROOT / "docs" / "gallery" / task / "keyframes.png") > 0.2


def test_the_gallery_grid_labels_each_frame(tmp_path):
    """The keyframe grid: frames in rows of three, each titled, the figure as tall as its rows."""
    from PIL import Image

    sys.path.insert(0, str(ROOT / "examples"))
    try:
        import gallery
    finally:
        sys.path.pop(0)
    frames = []
    for k in range(4):
        frame = tmp_path / f"frame_{k}.png"
        Image.new("RGB", (64, 48), (40 * k, 200, 90)).save(frame)
        frames.append(frame)
    out = gallery.keyframe_grid(frames, [f"step {k}" for k in range(4)], tmp_path / "grid.png")
    with Image.open(out) as im:
        width, height = im.size
    assert (width, height) == (960, 510)  # 3 columns x 2 rows at 3.2 x 2.55 in, 100 dpi
    assert _non_blank(out) > 0.2


def test_the_readme_is_short_and_points_to_the_pages():
    """The README introduces (at most 250 lines) and every page it links exists."""
    text = (ROOT / "README.md").read_text()
    assert len(text.splitlines()) <= 250
    links = re.findall(r"\]\(((?:docs/|CHANGELOG|LICENSE)[^)#]*)", text)
    assert len(links) >= 15
    for link in links:
        assert (ROOT / link).exists(), link


def test_one_version_in_the_package_the_command_and_the_changelog(capsys):
    """pyproject's version is the package's, `uamkit --version` prints it, and the changelog
    has a section for it (Keep a Changelog: Unreleased first, then by version)."""
    import tomllib

    import uamkit
    from uamkit.cli.main import main

    version = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["version"]
    assert uamkit.__version__ == version
    with pytest.raises(SystemExit) as done:
        main(["--version"])
    assert done.value.code == 0 and capsys.readouterr().out.strip() == f"uamkit {version}"
    headings = re.findall(r"^## \[([^\]]+)\]", (ROOT / "CHANGELOG.md").read_text(), re.M)
    assert headings[0] == "Unreleased" and version in headings
    sections = re.findall(r"^### (\w+)", (ROOT / "CHANGELOG.md").read_text(), re.M)
    assert set(sections) <= {"Added", "Changed", "Deprecated", "Removed", "Fixed", "Security"}
