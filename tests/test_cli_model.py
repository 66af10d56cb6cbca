"""``uamkit model`` and ``uamkit demo`` run headless and report the paper's numbers."""

from __future__ import annotations

import json
import subprocess
import sys

import mujoco
import pinocchio as pin
import pytest

from uamkit.cli.main import main


def test_model_json_reports_the_done_criteria(capsys):
    """--json gives 1.21 kg, 41.6 N, 16 motors, 8 gimbal joints and the arm joint names."""
    assert main(["model", "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["total_mass_kg"] == pytest.approx(1.21, abs=0.005)
    assert s["max_total_thrust_n"] == pytest.approx(41.6)
    assert s["motor_count"] == 16
    assert s["gimbal_joint_count"] == 8
    assert s["arm_joints"] == ["arm_joint_1", "arm_joint_2", "arm_joint_3", "gripper"]
    assert s["hover_thrust_per_generator_n"] == pytest.approx(1.21 * 9.81 / 4)


def test_model_exports_load_in_both_engines(tmp_path, capsys):
    """--export-urdf and --export-mjcf write files that Pinocchio and MuJoCo load."""
    urdf, mjcf = tmp_path / "uam.urdf", tmp_path / "sub" / "uam.xml"
    assert main(["model", "--export-urdf", str(urdf), "--export-mjcf", str(mjcf)]) == 0
    assert "thrust-to-weight" in capsys.readouterr().out
    model = pin.buildModelFromUrdf(str(urdf))
    assert model.nv == 13  # 8 gimbals + 3 arm + 2 fingers (mimic not collapsed here)
    assert model.nq == 17  # the 4 continuous tilting joints take (cos, sin) each
    mj = mujoco.MjModel.from_xml_path(str(mjcf))
    assert mj.nu == 16 + 3 + 1


def test_bad_arm_configuration_exits_non_zero(capsys):
    """A q_M of the wrong size or outside the limits names the problem and exits 2."""
    assert main(["model", "--arm", "0,0,0"]) == 2
    assert "4 values" in capsys.readouterr().err
    assert main(["model", "--arm", "0,3.0,0,0.01"]) == 2
    assert "arm[1] (arm_joint_2)" in capsys.readouterr().err


def test_console_script_runs():
    """The installed ``uamkit`` entry point works as a subprocess."""
    out = subprocess.run(
        [sys.executable, "-m", "uamkit.cli.main", "model", "--json"],
        capture_output=True,
        text=True,
        check=True,
    )
    assert json.loads(out.stdout)["motor_count"] == 16


def test_demo_runs_the_drawer_task_end_to_end(tmp_path, capsys):
    """`uamkit demo` plans and flies the drawer task; the task checks pass in the simulator."""
    out = tmp_path / "demo"
    assert main(["demo", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert str(out.resolve()) in text and "planned all 6 steps" in text
    for name in ("plan.json", "summary.json", "timeseries.npz", "model/uam.urdf", "model/uam.xml"):
        assert (out / name).is_file()
    summary = json.loads((out / "summary.json").read_text())
    assert summary["success"] is True and summary["plan"]["success"] is True
    sim = summary["sim"]
    assert (
        sim["success"] is True
        and sim["task_checks"]
        and all(c["passed"] for c in sim["task_checks"])
    )
    assert {
        "duration_s",
        "wall_time_s",
        "real_time_factor",
        "position_rmse_m",
        "attitude_rmse_deg",
        "arm_rmse_rad",
        "max_position_error_m",
        "saturation_fraction",
        "interference_loss_mean",
        "interference_loss_max",
        "allocator_us_per_call",
        "realized",
    } <= set(sim)
    assert sim["allocator"] == "downwash" and sim["config"]["interaction"]["enabled"] is True
    assert 0 < sim["interference_loss_mean"] <= sim["interference_loss_max"] < 0.5
    assert sim["position_rmse_m"] < 0.03 and sim["attitude_rmse_deg"] < 3.0
    _check_pictures(out, n_steps=6)


def _check_pictures(out, n_steps):
    """Plots decode and are not blank, SVGs and the report parse, the GIF has every frame."""
    import html.parser
    import xml.etree.ElementTree as ET

    import numpy as np
    from PIL import Image

    for name in ("dof", "errors", "generators", "rotors", "world"):
        with Image.open(out / f"{name}.png") as im:
            img = np.asarray(im.convert("L"), dtype=float)
        assert img.shape[0] > 200 and img.std() > 5.0  # not a blank page
        ET.parse(out / f"{name}.svg")
    keyframes = sorted(out.glob("keyframe_*.png"))
    assert len(keyframes) == n_steps
    with Image.open(keyframes[1]) as im:
        frame = np.asarray(im.convert("RGB"), dtype=float)
    assert frame.shape == (480, 640, 3) and frame.std() > 5.0
    with Image.open(out / "run.gif") as gif, np.load(out / "timeseries.npz") as ts:
        expected = len(np.arange(0, ts["t"][-1] + 1e-9, 0.1)[::2])
        assert abs(gif.n_frames - expected) <= 1
    report = (out / "report.html").read_text()
    parser = html.parser.HTMLParser()
    parser.feed(report)
    assert (out / "replay.html").stat().st_size > 50_000
    for link in ("dof.png", "keyframe_01.png", "run.gif", "summary.json", "replay.html"):
        assert link in report
    assert "Task checks" in report and "toy in place" in report
