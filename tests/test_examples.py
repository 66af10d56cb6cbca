"""The examples/ scripts run on the public API, from a folder outside the checkout."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def _run(tmp_path: Path, script: str, *args: str) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    return subprocess.run(
        [sys.executable, str(EXAMPLES / script), *args],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=600,
        env=env,
    )


def test_one_action_example_plans_over_the_wall(tmp_path):
    done = _run(tmp_path, "one_action.py")
    assert done.returncode == 0, done.stderr
    assert "verified True" in done.stdout


def test_task_in_code_example_opens_and_closes_the_drawer(tmp_path):
    done = _run(tmp_path, "task_in_code.py", "out")
    assert done.returncode == 0, done.stderr
    plan = json.loads((tmp_path / "out" / "plan.json").read_text())
    closed = plan["objects_final"]["cabinet"]["joints"]["drawer_joint"]
    assert closed == pytest.approx(0.0, abs=0.001)  # closing means closed
    assert [s["action"] for s in plan["steps"]] == ["grasp", "articulate", "articulate", "release"]


@pytest.mark.slow
def test_plan_and_fly_example_flies_the_drawer_task(tmp_path):
    done = _run(tmp_path, "plan_and_fly.py", "drawer", "out")
    assert done.returncode == 0, done.stdout + done.stderr
    assert "flown: success True" in done.stdout
    assert (tmp_path / "out" / "plan.json").is_file()
