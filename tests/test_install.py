"""uamkit installed as a user installs it (a wheel, not the checkout) runs by name from any
folder: `uamkit plan drawer --out DIR` finds its shipped scenario and models in the package."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _run(cmd: list[str], cwd: Path, **kw) -> subprocess.CompletedProcess[str]:
    return subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, timeout=900, **kw)


@pytest.mark.slow
def test_non_editable_install_runs_by_name_outside_the_checkout(tmp_path):
    # the wheel, built offline with the pinned setuptools of the dev extra
    wheels = tmp_path / "wheels"
    done = _run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            "--no-deps",
            "--no-build-isolation",
            "--no-index",
            "--quiet",
            "-w",
            str(wheels),
            str(ROOT),
        ],
        tmp_path,
    )
    assert done.returncode == 0, done.stdout + done.stderr
    (wheel,) = wheels.glob("uamkit-*.whl")
    # a fresh virtual environment that sees the project's dependencies but not its checkout
    venv = tmp_path / "venv"
    assert (
        _run([sys.executable, "-m", "venv", "--without-pip", str(venv)], tmp_path).returncode == 0
    )
    py = venv / "bin" / "python"
    site = _run(
        [str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"], tmp_path
    )
    deps = sysconfig.get_paths()["purelib"]  # a site dir: its own .pth files (cmeel) count
    (Path(site.stdout.strip()) / "deps.pth").write_text(f"import site; site.addsitedir({deps!r})\n")
    done = _run(
        [
            sys.executable,
            "-m",
            "pip",
            "--python",
            str(py),
            "install",
            "--no-deps",
            "--no-index",
            "--quiet",
            str(wheel),
        ],
        tmp_path,
    )
    assert done.returncode == 0, done.stdout + done.stderr
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    where = _run([str(py), "-c", "import uamkit; print(uamkit.__file__)"], elsewhere)
    assert str(venv) in where.stdout and str(ROOT / "src") not in where.stdout, where.stdout
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    done = _run(
        [str(venv / "bin" / "uamkit"), "plan", "drawer", "--out", "out"], elsewhere, env=env
    )
    assert done.returncode == 0, done.stdout + done.stderr
    summary = json.loads((elsewhere / "out" / "summary.json").read_text())
    assert summary["success"] is True and len(summary["plan"]["steps"]) == 6
    plan = json.loads((elsewhere / "out" / "plan.json").read_text())
    assert plan["scenario_file"].startswith(str(venv))  # the packaged scenario


def test_shipped_scenarios_resolve_by_name_from_any_folder(tmp_path, monkeypatch):
    """A shipped name resolves to the package's asset; a path keeps working; an unknown name
    is refused with the shipped ones listed."""
    from uamkit.errors import ScenarioError
    from uamkit.scenario import scenario_path, shipped_scenarios

    monkeypatch.chdir(tmp_path)
    assert set(shipped_scenarios()) == {
        "drawer",
        "cabinet",
        "lightbulb",
        "drawer_goals",
        "cabinet_goals",
        "lightbulb_goals",
        "room",
    }
    path = scenario_path("drawer")
    assert path.is_file() and path.parent.name == "scenarios"
    (tmp_path / "mine.toml").write_text(path.read_text())
    assert scenario_path("mine.toml") == Path("mine.toml")
    with pytest.raises(
        ScenarioError,
        match="shipped scenarios: cabinet, cabinet_goals, drawer, drawer_goals, lightbulb",
    ):
        scenario_path("drawers")
