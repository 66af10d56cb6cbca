"""Flying for real, proven on the twin: the rig file refused before anything connects, the
setpoint maps, each link's wire protocol against the client library the hardware uses, the
pre-flight refusal, and (slow) the twin and `uamkit fly` as two processes flying the drawer in
real time, the watchdog landing it when motion capture is cut, and the MCAP log."""

from __future__ import annotations

import json
import math
import os
import socket
import subprocess
import sys
import threading
import time
import tomllib
from pathlib import Path

import numpy as np
import pytest
import tomli_w

from uamkit.assets import asset_path
from uamkit.cli.main import main
from uamkit.control.allocation import NullspaceAllocator
from uamkit.errors import ParameterError
from uamkit.models.params import default_params
from uamkit.rig.config import RadioConfig, RigError, ServoConfig, load_rig, parse_rig
from uamkit.rig.setpoints import (
    command_to_thrust,
    gimbal_angles,
    quad_attitude,
    roll_pitch_yaw,
    thrust_axis,
    thrust_to_command,
)
from uamkit.spatial import rpy_to_matrix

pytest.importorskip("cflib")
pytest.importorskip("dynamixel_sdk")
pytest.importorskip("natnet")
pytest.importorskip("mcap")

TWIN_RIG = asset_path("rigs") / "twin.toml"


def _free_udp_ports(n: int) -> list[int]:
    socks = []
    for _ in range(n):
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind(("127.0.0.1", 0))
        socks.append(s)
    ports = [s.getsockname()[1] for s in socks]
    for s in socks:
        s.close()
    return ports


def _rig(tmp_path: Path, **over) -> tuple[Path, dict]:
    """The shipped twin rig on free ports and a private servo link, with overrides (a table's
    keys, or a top-level key's value)."""
    raw = tomllib.loads(TWIN_RIG.read_text())
    ports = _free_udp_ports(5)
    raw["mocap"]["command_port"] = ports[0]
    raw["radios"]["uris"] = [f"udp://127.0.0.1:{p}" for p in ports[1:]]
    raw["radios"]["connect_timeout_s"] = 4.0
    raw["servos"]["port"] = str(tmp_path / "servos")
    for table, values in over.items():
        if isinstance(values, dict):
            raw[table].update(values)
        else:
            raw[table] = values
    path = tmp_path / "rig.toml"
    path.write_text(tomli_w.dumps(raw))
    return path, raw


def test_a_rig_file_with_a_bad_field_is_refused_before_anything_connects(tmp_path, capsys):
    """Each bad field is named with its path and what is valid; `uamkit fly` exits 2 at once,
    writing nothing."""
    raw = tomllib.loads(TWIN_RIG.read_text())
    for table, key, value, needle in (
        ("radios", "thrust_max_n", -1.0, "radios.thrust_max_n"),
        ("radios", "uris", ["udp://127.0.0.1:1"] * 3, "expected 4"),
        ("radios", "uris", ["http://x"] * 4, "radios.uris[0]"),
        ("radios", "thrust_curve", [0.0, 2.0], "radios.thrust_curve"),
        ("mocap", "kind", "kinect", "mocap.kind"),
        ("servos", "ids", [1, 1, 2], "servos.ids"),
        ("safety", "on_stop", "panic", "safety.on_stop"),
        ("safety", "speed", 3, "safety.speed"),
        (None, "grasp_compensation", 1, "grasp_compensation"),
        (None, "replan_hz", -1.0, "replan_hz"),
        (None, "replan_clearance_m", 0.005, "replan_clearance_m.*beside its loop"),
        (None, "time_scale", 0.0, "time_scale"),
        (None, "time_scale", 2.0, "time_scale"),
    ):
        bad = {k: dict(v) if isinstance(v, dict) else v for k, v in raw.items()}
        (bad if table is None else bad[table])[key] = value
        with pytest.raises(RigError, match=needle.replace("[", r"\[").replace("]", r"\]")):
            parse_rig(bad, "bad.toml")
    path = tmp_path / "bad.toml"
    raw["radios"]["thrust_max_n"] = -1.0
    path.write_text(tomli_w.dumps(raw))
    out = tmp_path / "out"
    t0 = time.monotonic()
    assert main(["fly", str(tmp_path / "noplan"), "--rig", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "radios.thrust_max_n" in err and "Traceback" not in err
    assert time.monotonic() - t0 < 5.0 and not out.exists()
    assert load_rig("twin").name == "twin"  # the shipped one, by name


def test_only_a_twin_runs_slower_than_real_time(tmp_path, capsys):
    """`time_scale` below 1 is refused on a rig with a real radio (named, with why), taken on
    the twin's links; `--time-scale` replaces the file's and is checked as it is."""
    raw = tomllib.loads(TWIN_RIG.read_text())
    assert parse_rig({**raw, "time_scale": 0.5}, "twin.toml").time_scale == 0.5
    real = {**raw, "radios": {**raw["radios"], "uris": ["radio://0/80/2M/E7E7E7E701"] * 4}}
    assert parse_rig(real, "lab.toml").time_scale == 1.0
    with pytest.raises(RigError, match=r"'time_scale' in lab.toml: got 0.5.*radio://0/80"):
        parse_rig({**real, "time_scale": 0.5}, "lab.toml")
    path = tmp_path / "lab.toml"
    path.write_text(tomli_w.dumps(real))
    out = tmp_path / "out"
    args = ["fly", str(tmp_path / "noplan"), "--rig", str(path), "--out", str(out)]
    assert main([*args, "--time-scale", "0.5"]) == 2
    err = capsys.readouterr().err
    assert "--time-scale: invalid parameter 'time_scale'" in err and "real time" in err
    assert not out.exists()


def test_the_rig_time_runs_at_its_scale_on_from_where_it_was(monkeypatch):
    """The rig's clock reads the wall clock's seconds times the scale, continuous as the scale
    changes, sleeps its seconds in wall seconds over the scale, and comes back to 1 after."""
    from uamkit.rig import timebase as clock

    wall = {"t": 100.0, "slept": []}
    monkeypatch.setattr(clock.time, "monotonic", lambda: wall["t"])
    monkeypatch.setattr(clock.time, "sleep", lambda s: wall["slept"].append(s))
    t0 = clock.now()
    wall["t"] += 2.0
    assert clock.now() - t0 == pytest.approx(2.0)
    with clock.scaled_time(0.25):
        t1 = clock.now()
        assert t1 == pytest.approx(t0 + 2.0) and clock.time_scale() == 0.25
        wall["t"] += 2.0
        assert clock.now() - t1 == pytest.approx(0.5)
        clock.sleep(0.1)
        assert wall["slept"] == [pytest.approx(0.4)]
    t2 = clock.now()
    assert t2 == pytest.approx(t1 + 0.5) and clock.time_scale() == 1.0
    wall["t"] += 1.0
    assert clock.now() - t2 == pytest.approx(1.0)
    with pytest.raises(ParameterError, match="time_scale"):
        clock.scaled_time(0.0).__enter__()


def test_a_twin_at_another_time_scale_is_refused_by_the_frame_rate(tmp_path, drawer_plan):
    """Motion capture streaming at 100 Hz on the wall clock while the loop runs at half of it
    (a twin started without the loop's `time_scale`): 200 Hz on the loop's clock, refused as
    the motion-capture rate with the hint; at the loop's own scale it passes."""
    from uamkit.models.platform import default_platform
    from uamkit.pipeline import load_plan_and_scenario
    from uamkit.rig import timebase as clock
    from uamkit.rig.fly import RigFlight
    from uamkit.rig.twin_links import NatNetServer

    plan, _, _ = load_plan_and_scenario(drawer_plan)
    path, raw = _rig(tmp_path, time_scale=0.5)
    server = NatNetServer("127.0.0.1", raw["mocap"]["command_port"], 1)
    stop = threading.Event()

    def serve() -> None:  # 100 frames a second on the wall clock
        t = time.monotonic()
        while not stop.is_set():
            server.poll()
            server.send(np.array([2.1, 0.3, 1.1]), np.array([0.0, 0.0, 0.0, 1.0]))
            t += 0.01
            time.sleep(max(0.0, t - time.monotonic()))

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    checks = {}
    try:
        for scale in (0.5, 1.0):
            rig = parse_rig({**raw, "time_scale": scale}, str(path))
            flight = RigFlight(default_platform(), plan, rig, tmp_path / f"out{scale}")
            with clock.scaled_time(scale):
                flight.mocap.connect()
                deadline = time.monotonic() + 30.0
                while flight.mocap.rate_hz() is None and time.monotonic() < deadline:
                    time.sleep(0.05)
                checks[scale] = flight._mocap_rate()
            flight._close({})
    finally:
        stop.set()
        thread.join()
        server.close()
    assert not checks[0.5].passed and "time_scale 0.5 here" in checks[0.5].detail
    assert checks[0.5].detail.startswith(("1", "2")), checks[0.5]  # about 200 Hz
    assert checks[1.0].passed, checks[1.0]


def test_setpoints_give_back_the_gimbal_angles(rng):
    """The allocation's angles as a stock firmware's roll and pitch (at the quadcopter's yaw)
    point the thrust where the allocation wanted it; the thrust curve inverts."""
    Rz = NullspaceAllocator(default_params()).Rz
    for _ in range(50):
        R = rpy_to_matrix(rng.uniform(-1.0, 1.0, 3))
        i = int(rng.integers(4))
        a, b = rng.uniform(-1.2, 1.2, 2)
        Ri = quad_attitude(R, Rz[i], a, b)
        roll, pitch, yaw = roll_pitch_yaw(Ri)
        axis = thrust_axis(roll, pitch, yaw)
        np.testing.assert_allclose(axis, Ri[:, 2], atol=1e-12)
        np.testing.assert_allclose(gimbal_angles(R, Rz[i], axis, a + 0.1), (a, b), atol=1e-9)
    radios = RadioConfig(uris=("udp://127.0.0.1:1",), thrust_max_n=10.0, thrust_curve=(0, 0.4, 0.6))
    for T in (0.0, 0.7, 3.3, 9.9):
        assert command_to_thrust(radios, thrust_to_command(radios, T)) == pytest.approx(T, abs=1e-3)


def test_the_rig_says_which_poses_are_new_frames():
    """The rig's estimator differences successive frames; a tick without a new frame (the
    same sample again) is marked not fresh, its velocity kept, so that the force observer
    does not read it as a measurement."""
    from uamkit.rig.fly import Estimator
    from uamkit.rig.links import Pose

    e, R = Estimator(blend=1.0), np.eye(3)
    first = Pose(1.0, np.zeros(3), R)
    for pose, fresh, v in (
        (first, True, 0.0),
        (Pose(1.01, np.array([0.01, 0.0, 0.0]), R), True, 1.0),
        (Pose(1.01, np.array([0.01, 0.0, 0.0]), R), False, 1.0),
        (Pose(1.03, np.array([0.03, 0.0, 0.0]), R), True, 1.0),
    ):
        e.update(pose)
        assert e.fresh is fresh and e.v[0] == pytest.approx(v)


def test_servo_twin_answers_the_dynamixel_sdk(tmp_path):
    """Through the SDK on the pseudo-terminal: ping, torque on, goals written by sync write
    land in the control table, positions set there come back by sync read."""
    from uamkit.rig.links import ADDR_GOAL_POSITION, ADDR_PRESENT_POSITION, Servos
    from uamkit.rig.twin_links import ServoServer

    link = str(tmp_path / "servos")
    server = ServoServer([1, 2, 3, 4], link)
    cfg = ServoConfig(port=link, ids=(1, 2, 3), gripper_id=4)
    bus = Servos(cfg)
    try:
        bus.connect()
        assert bus.torque_on() == []
        bus._write_now(np.array([0.1, -0.2, 0.3]), 0.01)  # a sync write has no answer

        def goals() -> list[int]:
            return [server.servos[i].get(ADDR_GOAL_POSITION, 4) for i in (1, 2, 3, 4)]

        deadline = time.monotonic() + 2.0
        while time.monotonic() < deadline and goals()[0] == 0:
            time.sleep(0.01)
        assert goals() == [round(2048 + cfg.ticks_per_rad * v) for v in (0.1, -0.2, 0.3)] + [
            round(2048 + cfg.gripper_ticks_per_m * 0.01)
        ]
        for i, ticks in zip((1, 2, 3, 4), (2100, 2000, 3000, 2448), strict=True):
            server.servos[i].set(ADDR_PRESENT_POSITION, 4, ticks)
        q, grip = bus._read_now()
        np.testing.assert_allclose(q, np.array([52, -48, 952]) / cfg.ticks_per_rad)
        assert grip == pytest.approx(400 / cfg.gripper_ticks_per_m)
    finally:
        bus.close()
        server.close()
    assert not os.path.lexists(link)


def test_crazyflie_twin_answers_cflib():
    """cflib connects (link service, protocol version, log and parameter tables), gets the
    battery from the log and the console line, and its setpoint arrives as sent."""
    from uamkit.rig.links import Radios
    from uamkit.rig.twin_links import CrazyflieServer

    (port,) = _free_udp_ports(1)
    server = CrazyflieServer(0, "127.0.0.1", port, battery_v=3.9)
    stop = threading.Event()

    def serve() -> None:
        while not stop.is_set():
            server.poll(time.monotonic())
            time.sleep(0.002)

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    console: list[str] = []
    radios = Radios(
        RadioConfig(uris=(f"udp://127.0.0.1:{port}",), connect_timeout_s=5.0),
        on_console=lambda i, text: console.append(text),
    )
    try:
        radios.connect()
        radios.send(0, 10.0, -20.0, 30000)
        deadline = time.monotonic() + 3.0
        while time.monotonic() < deadline and (radios.battery_v[0] is None or not console):
            time.sleep(0.05)
        assert radios.battery_v[0] == pytest.approx(3.9, abs=1e-6)
        sp = server.setpoint
        assert math.degrees(sp.roll) == pytest.approx(10.0, abs=1e-4)
        assert math.degrees(sp.pitch) == pytest.approx(-20.0, abs=1e-4)
        assert sp.thrust == 30000 and "armed" in "".join(console)
    finally:
        radios.close()
        stop.set()
        thread.join()
        server.close()


@pytest.fixture(scope="module")
def drawer_plan(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("rig") / "plan"
    assert main(["plan", "drawer", "--out", str(out)]) == 0
    return out


def test_a_refused_radio_link_refuses_to_arm_with_the_uri(tmp_path, drawer_plan, capsys):
    """Motion capture up (a NatNet server here), the radio links' ports closed: the pre-flight
    check refuses to arm, exit 1, naming the first URI; the log and the summary say so."""
    from uamkit.rig.twin_links import NatNetServer

    path, raw = _rig(tmp_path)
    server = NatNetServer("127.0.0.1", raw["mocap"]["command_port"], 1)
    stop = threading.Event()

    def serve() -> None:
        while not stop.is_set():
            server.poll()
            server.send(np.array([2.1, 0.3, 1.1]), np.array([0.0, 0.0, 0.0, 1.0]))
            time.sleep(0.01)

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    out = tmp_path / "fly"
    try:
        assert main(["fly", str(drawer_plan), "--rig", str(path), "--out", str(out)]) == 1
    finally:
        stop.set()
        thread.join()
        server.close()
    err = capsys.readouterr().err
    uri = raw["radios"]["uris"][0]
    assert f"refused to arm: radio link {uri}" in err and "Traceback" not in err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["armed"] is False
    assert [c["passed"] for c in summary["preflight"]] == [True, False]
    assert (out / "flight.mcap").is_file()


def test_radio_links_stop_their_latency_pings_before_closing():
    """cflib pings each link from a thread of its own; a ping on a socket already closed makes
    that thread's error callback join the thread itself (a RuntimeError traceback at every
    landing, seen once in the Ctrl-C test). The links stop the pings first, then close."""
    from uamkit.rig.links import Radios

    calls = []

    class Stats:
        def stop(self):
            calls.append("stop pings")

    class Link:
        link_statistics = Stats()

        def close_link(self):
            calls.append("close")

    radios = Radios(RadioConfig(uris=("udp://127.0.0.1:1",) * 2))
    radios.cfs = [Link(), Link()]
    radios.close()
    assert calls == ["stop pings", "close"] * 2 and radios.cfs == []


def test_the_rig_file_turns_the_grasp_compensation_off(tmp_path, drawer_plan):
    """`grasp_compensation = false` in the rig file: the flight carries no grasp offset (as
    the simulator's `[sim] grasp_compensation = false`); true (the twin rig's) carries it."""
    from uamkit.control.grasp import GraspCompensation
    from uamkit.models.platform import default_platform
    from uamkit.pipeline import load_plan_and_scenario
    from uamkit.rig.fly import RigFlight

    plan, _, _ = load_plan_and_scenario(drawer_plan)
    for value, kind in ((None, GraspCompensation), (False, type(None))):
        path, raw = _rig(tmp_path)
        if value is not None:
            raw["grasp_compensation"] = value
        rig = parse_rig(raw, str(path))
        assert rig.grasp_compensation is (value is None)
        flight = RigFlight(default_platform(), plan, rig, tmp_path / f"out_{value}")
        try:
            assert isinstance(flight.core.grasp, kind)
        finally:
            flight.log.close()


def _start_twin(plan: Path, rig: Path, out: Path, *extra: str) -> subprocess.Popen:
    env = dict(os.environ, MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"))
    cmd = [sys.executable, "-m", "uamkit.cli.main", "twin", str(plan), "--rig", str(rig)]
    proc = subprocess.Popen(
        [*cmd, "--out", str(out), "--exit-after-idle", "3", *extra],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    line = proc.stdout.readline()  # type: ignore[union-attr]
    assert "ready" in line, line + proc.stderr.read()  # type: ignore[union-attr]
    return proc


def _fly(plan: Path, rig: Path, out: Path) -> subprocess.CompletedProcess:
    cmd = [sys.executable, "-m", "uamkit.cli.main", "fly", str(plan), "--rig", str(rig)]
    return subprocess.run([*cmd, "--out", str(out)], capture_output=True, text=True, timeout=240)


@pytest.fixture(scope="module")
def twin_flight(tmp_path_factory, drawer_plan):
    """The twin and `uamkit fly` as two processes on 127.0.0.1, the drawer plan at half of real
    time (the rig's `time_scale`: a shared 2-core machine keeps the two and the replanner's
    process at it), replanning at 5 Hz with 0.2 s latency."""
    tmp = tmp_path_factory.mktemp("twin")
    rig, _ = _rig(tmp, time_scale=0.5, replan_hz=5.0, replan_latency_s=0.2)
    twin = _start_twin(drawer_plan, rig, tmp / "twin")
    fly = _fly(drawer_plan, rig, tmp / "fly")
    out, err = twin.communicate(timeout=60)
    return tmp, fly, twin.returncode, out + err


@pytest.mark.slow
def test_twin_flies_the_drawer_plan_through_its_links_replanning(twin_flight):
    """To the end and landed: the drawer opened and closed and the toy in it by the twin's task
    checks (the simulator's, and the toy inside the drawer), position RMSE within 2 cm, under
    5 % of the loop's deadlines missed (0-0.2 % at half of real time on a 2-core machine whose
    host took a tenth to a quarter of its time; in real time there, 5-6 %), jitter reported,
    the motion capture's rate measured on the rig's time; the replans (80 of 82 used there)
    mostly used, none unanswered; both processes exit cleanly."""
    tmp, fly, twin_code, twin_text = twin_flight
    assert fly.returncode == 0, fly.stdout + fly.stderr
    assert twin_code == 0, twin_text
    summary = json.loads((tmp / "fly" / "summary.json").read_text())
    f = summary["flight"]
    assert summary["success"] and f["completed_plan"] and f["landed"]
    assert f["position_rmse_m"] < 0.02
    assert f["deadline_miss_share"] < 0.05 and f["jitter_ms"] >= 0 and "max_late_ms" in f
    rate = next(c for c in summary["preflight"] if c["name"] == "motion-capture rate")
    assert rate["passed"] and rate["detail"].startswith(("9", "10", "11")), rate
    twin = json.loads((tmp / "twin" / "twin_summary.json").read_text())
    names = {c["name"]: c["passed"] for c in twin["task_checks"]}
    assert twin["success"], twin["task_checks"]
    assert names["toy inside cabinet/drawer"] and names["toy in place"]
    assert any("drawer_joint" in n for n in names)
    # the drawer was opened in between: the gripper let go of the handle with it open
    assert [e["action"] for e in twin["gripper_events"]][:2] == ["close", "open"]
    for name in ("dof", "errors", "generators"):
        assert (tmp / "fly" / f"{name}.png").is_file()
    r = summary["replanning"]
    assert r["on"] and r["requested"] >= 20 and r["used"] >= r["requested"] / 2, r
    assert r["used"] + r["late"] + r["rejected"] + r["unanswered"] == r["requested"], r


@pytest.mark.slow
def test_the_flight_log_opens_with_mcap_and_holds_every_channel(twin_flight):
    from uamkit.rig.record import CHANNELS, read_log

    tmp, *_ = twin_flight
    log = read_log(tmp / "fly" / "flight.mcap")
    assert set(log) == set(CHANNELS)
    replanning = json.loads((tmp / "fly" / "summary.json").read_text())["replanning"]
    assert len(log["/replan"]) == replanning["requested"] - replanning["unanswered"]
    assert len(log["/mocap/pose"]) > 2000 and len(log["/setpoints"]) > 2000
    assert log["/battery"][0]["volts"][0] > 3.5 and log["/console"]
    assert {e["event"] for e in log["/watchdog"]} >= {"plan done", "motors cut"}
    # each closing's grasp offset, measured from motion capture and the encoders, a few mm
    grasps = log["/grasp"]
    assert grasps and grasps[0]["object"] == "cabinet"
    assert all(np.linalg.norm(g["offset_tcp_m"]) < 0.05 for g in grasps)


@pytest.mark.slow
def test_motion_capture_cut_mid_flight_lands_the_platform(tmp_path, drawer_plan):
    """Motion capture stops 4 s into the flight: the watchdog switches to the blind descent
    within its timeout, cuts the motors after the configured descent, the platform is down on
    the twin's floor, and neither process crashes."""
    rig, raw = _rig(tmp_path, time_scale=0.5)
    twin = _start_twin(drawer_plan, rig, tmp_path / "twin", "--cut-mocap-at", "4")
    fly = _fly(drawer_plan, rig, tmp_path / "fly")
    out, err = twin.communicate(timeout=60)
    # the plan not flown to its end: the twin's task checks fail, and it says so
    assert twin.returncode == 1 and "task check(s) failed" in err, out + err
    assert "Traceback" not in err, err
    assert fly.returncode == 1 and "Traceback" not in fly.stderr, fly.stderr
    assert "watchdog" in fly.stderr and "motion capture lost" in fly.stderr
    events = json.loads((tmp_path / "fly" / "summary.json").read_text())["flight"]
    events = events["watchdog_events"]
    lost, cut = events[0], events[-1]
    assert lost["event"] == "motion capture lost" and lost["mode"] == "blind"
    assert cut["event"] == "motors cut" and cut["detail"] == "blind descent over"
    s = raw["safety"]
    assert cut["t"] - lost["t"] == pytest.approx(s["blind_land_s"], abs=0.1)
    twin_summary = json.loads((tmp_path / "twin" / "twin_summary.json").read_text())
    down = ("landed", "floor_contact", "final_base_position_m", "final_base_speed_m_s")
    assert twin_summary["landed"] and twin_summary["floor_contact"], {
        k: twin_summary[k] for k in (*down, "simulated_s", "max_lag_s")
    }


@pytest.mark.slow
def test_ctrl_c_lands_and_logs_it(tmp_path, drawer_plan):
    """SIGINT (Ctrl-C) mid-flight: the watchdog records the stop, the platform lands under
    control (on_stop = land), the motors are cut, and `uamkit fly` exits 1 without a
    traceback, its log whole."""
    import signal

    from uamkit.rig.record import read_log

    rig, _ = _rig(tmp_path, time_scale=0.5)
    twin = _start_twin(drawer_plan, rig, tmp_path / "twin")
    cmd = [sys.executable, "-m", "uamkit.cli.main", "fly", str(drawer_plan), "--rig", str(rig)]
    fly = subprocess.Popen(
        [*cmd, "--out", str(tmp_path / "fly")],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and not (tmp_path / "fly" / "flight.mcap.partial").exists():
        time.sleep(0.2)
    time.sleep(10.0)  # flying (5 s on the rig's time)
    fly.send_signal(signal.SIGINT)
    _out, err = fly.communicate(timeout=60)
    twin.communicate(timeout=60)
    assert fly.returncode == 1 and "Traceback" not in err, err
    summary = json.loads((tmp_path / "fly" / "summary.json").read_text())
    events = [e["event"] for e in summary["flight"]["watchdog_events"]]
    assert events[0] == "stop requested" and events[-1] == "motors cut"
    assert summary["flight"]["landed"] and not summary["flight"]["completed_plan"]
    log = read_log(tmp_path / "fly" / "flight.mcap")
    assert [w["event"] for w in log["/watchdog"]] == events


def test_the_rig_feeds_forward_what_the_simulator_weighs(drawer_plan, monkeypatch):
    """What `uamkit fly` tells the flight controller the gripper carries at each closing (from
    the plan's attachment and the object's model) is what the simulator hands it from the weld
    (the object's bodies seen from the palm as the gripper closes): the same mass, the CoM
    within the few millimetres the flight is off its plan there; None for the handle."""
    from uamkit.control.vehicle import FlightController
    from uamkit.pipeline import load_plan_and_scenario, simulate_plan
    from uamkit.rig.fly import carried_payloads
    from uamkit.tasks.runner import robot_platform

    plan, scenario, _ = load_plan_and_scenario(drawer_plan)
    planned = carried_payloads(robot_platform(scenario.task), plan, scenario.world)
    assert [p is None for p in planned] == [True, False, True]  # handle, toy, handle
    seen = []
    original = FlightController.set_payload

    def record(self, inertia):
        seen.append(inertia)
        original(self, inertia)

    monkeypatch.setattr(FlightController, "set_payload", record)
    simulate_plan(plan, scenario)
    closes = [s for s in seen if s is not None]
    assert len(closes) == 1
    a, b = planned[1], closes[0]
    assert a.mass == pytest.approx(b.mass, abs=1e-12) and a.mass > 0.0
    np.testing.assert_allclose(a.lever, b.lever, atol=0.01)
    np.testing.assert_allclose(a.inertia, b.inertia, atol=2e-6)  # about the CoM (3e-5 scale)


def test_the_rig_replans_beside_its_loop(tmp_path, drawer_plan):
    """With `replan_hz` in the rig file, the pre-flight check waits for the replanner's process
    (it planned the plan's scenario again and found the plan flown); the loop's replanner then
    sends it each replan and takes its answers without waiting (here the plan's clock is held
    until one comes, so that no answer is late however loaded the machine), splices them in,
    logs each outcome on `/replan`, and the summary counts them."""
    from uamkit.models.platform import default_platform
    from uamkit.pipeline import load_plan_and_scenario
    from uamkit.rig.fly import RigFlight
    from uamkit.rig.record import read_log

    plan, _, _ = load_plan_and_scenario(drawer_plan)
    path, raw = _rig(tmp_path, replan_hz=5.0, replan_latency_s=1.0)
    flight = RigFlight(default_platform(), plan, parse_rig(raw, str(path)), tmp_path / "out")
    summary: dict = {}
    try:
        check = flight._replanning_ready()
        assert check.passed, check.detail
        rp, refs = flight.core.replanner, flight.refs
        rows = np.flatnonzero(
            refs.segment
            == max(
                range(len(rp.segments)),
                key=lambda k: (rp.segments[k].replans, rp.segments[k].ref.duration),
            )
        )
        spliced = 0
        for row in rows[10 : len(rows) // 2 : 20]:
            t = float(refs.t[row])
            rp.tick(t, refs.q[row, :3] + 0.01, refs, int(row))
            deadline = time.monotonic() + 60.0
            while rp.pending is not None and time.monotonic() < deadline:
                spliced += rp.tick(t, refs.q[row, :3] + 0.01, refs, int(row))
                time.sleep(0.005)
        stats = flight._replanning()
    finally:
        flight._close(summary)
    assert spliced >= 1 and stats["on"] and stats["late"] == 0
    assert stats["used"] + stats["rejected"] == stats["requested"] >= 2
    assert summary["replanning"]["requested"] == stats["requested"]
    outcomes = [m["outcome"] for m in read_log(tmp_path / "out" / "flight.mcap")["/replan"]]
    assert outcomes.count("used") == stats["used"] and len(outcomes) == stats["requested"]
    assert not flight.remote.process.is_alive()
