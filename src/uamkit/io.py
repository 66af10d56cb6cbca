"""Result files are written atomically: a reader never sees a half-written file."""

from __future__ import annotations

import importlib.metadata
import json
import os
import platform
import subprocess
import tempfile
from pathlib import Path
from typing import Any


def write_text_atomic(path: str | Path, text: str) -> Path:
    """Write ``text`` to ``path`` through a temporary file and a rename."""
    return write_bytes_atomic(path, text.encode())


def write_bytes_atomic(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` through a temporary file and a rename."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", dir=p.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.replace(tmp, p)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return p


def write_json_atomic(path: str | Path, obj: Any) -> Path:
    """Write ``obj`` as indented JSON, atomically."""
    return write_text_atomic(path, json.dumps(obj, indent=2) + "\n")


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _commit() -> str | None:
    """The checkout's commit where uamkit runs from one (an editable install), else None;
    with ``+modified`` where the package's source differs from that commit (a result made
    with changes not yet committed says so)."""
    here = Path(__file__).resolve().parent
    try:
        done = subprocess.run(
            ["git", "-C", str(here), "rev-parse", "--short", "HEAD"],
            capture_output=True,
            text=True,
            timeout=10,
        )
        if done.returncode != 0 or not done.stdout.strip():
            return None
        changed = subprocess.run(
            ["git", "-C", str(here), "diff", "--quiet", "HEAD", "--", "."],
            capture_output=True,
            timeout=10,
        )
    except (OSError, subprocess.TimeoutExpired):
        return None
    commit = done.stdout.strip()
    return f"{commit}+modified" if changed.returncode == 1 else commit


def provenance() -> dict[str, Any]:
    """What a result was made with: the uamkit version, the commit (in a checkout), the CPU
    model and its cores, the Python version; results and benchmarks state it."""
    try:
        version = importlib.metadata.version("uamkit")
    except importlib.metadata.PackageNotFoundError:
        version = "unknown"
    return {
        "uamkit": version,
        "commit": _commit(),
        "cpu": _cpu_model(),
        "cores": os.cpu_count(),
        "python": platform.python_version(),
    }


def provenance_line(made: dict[str, Any] | None = None) -> str:
    """:func:`provenance` in words: "uamkit 0.1.0 at abc1234, AMD EPYC (2 cores)"."""
    m = made or provenance()
    at = f" at {m['commit']}" if m.get("commit") else ""
    return f"uamkit {m['uamkit']}{at}, {m['cpu']} ({m['cores']} cores)"
