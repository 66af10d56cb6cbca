"""The links to the hardware, each on the library the field already uses: motion capture
through ``natnet`` (OptiTrack NatNet) or ``motioncapture`` (libmotioncapture: Vicon, OptiTrack,
Qualisys, VRPN), the quadcopters through ``cflib``, the arm's servos through ``dynamixel-sdk``
(Protocol 2.0). Nothing here re-implements what those libraries do; they are the optional
``[rig]`` extra, and a missing one is named with the command that installs it.
"""

from __future__ import annotations

import collections
import contextlib
import importlib
import logging
import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from uamkit.rig import timebase
from uamkit.rig.config import MocapConfig, RadioConfig, RigError, ServoConfig

# Dynamixel X-series control table (Protocol 2.0)
ADDR_TORQUE_ENABLE = 64
ADDR_GOAL_POSITION = 116
ADDR_PRESENT_POSITION = 132
ADDR_PRESENT_VOLTAGE = 144
LOG_BATTERY = "pm.vbat"


def require(module: str) -> Any:
    """Import one of the rig's libraries, or say how to install it."""
    try:
        return importlib.import_module(module)
    except ImportError:
        raise RigError(
            f"the rig needs the Python package behind '{module}': pip install 'uamkit[rig]' "
            "(cflib, dynamixel-sdk, motioncapture, natnet, mcap)"
        ) from None


@dataclass(frozen=True)
class Pose:
    """A motion-capture sample of the platform's rigid body (world frame)."""

    t: float  # when it arrived (the rig's time, uamkit.rig.timebase.now)
    p: np.ndarray
    R: np.ndarray
    valid: bool = True


def quat_xyzw_to_matrix(q: Any) -> np.ndarray:
    x, y, z, w = (float(v) for v in q)
    n = math.sqrt(x * x + y * y + z * z + w * w) or 1.0
    x, y, z, w = x / n, y / n, z / n, w / n
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


class MocapSource:
    """The latest pose of the platform's body, from a background stream."""

    def __init__(self, cfg: MocapConfig):
        self.cfg = cfg
        self._latest: Pose | None = None
        self._lock = threading.Lock()
        self.frames = 0
        self.arrivals: collections.deque[float] = collections.deque(maxlen=50)
        self._client: Any = None
        self._thread: threading.Thread | None = None
        self._stop = False

    def _put(self, p: Any, R: np.ndarray, valid: bool) -> None:
        pose = Pose(timebase.now(), np.array(p, dtype=float), R, valid)
        with self._lock:
            self._latest = pose
            self.frames += 1
            self.arrivals.append(pose.t)

    def rate_hz(self) -> float | None:
        """The frames' rate on the rig's time: one over the median gap of the last 50 (None:
        under 70 frames yet, so that a burst as the stream starts is out of them)."""
        with self._lock:
            t = np.array(self.arrivals)
        gap = float(np.median(np.diff(t))) if self.frames >= 70 else 0.0
        return 1.0 / gap if gap > 0 else None

    def latest(self) -> Pose | None:
        with self._lock:
            return self._latest

    def connect(self, timeout_s: float = 5.0) -> None:
        """Start the stream; the server not answering is refused, named."""
        c = self.cfg
        if c.kind == "natnet":
            natnet = require("natnet")
            client = natnet.NatNetClient(
                server_ip_address=c.host,
                local_ip_address="127.0.0.1" if c.host.startswith("127.") else "0.0.0.0",
                command_port=c.command_port,
                use_multicast=False,
            )
            client.on_data_frame_received_event.handlers.append(self._natnet_frame)
            try:
                client.connect(timeout=timeout_s)
            except (TimeoutError, OSError) as exc:
                raise RigError(
                    f"motion capture: no NatNet server answered at {c.host}:{c.command_port} "
                    f"within {timeout_s:g} s ({type(exc).__name__})"
                ) from None
            client.run_async()
            self._client = client
            return
        mc = require("motioncapture")
        try:
            self._client = mc.connect(c.kind, {"hostname": c.host} if c.kind != "mock" else {})
        except RuntimeError as exc:
            raise RigError(f"motion capture: {c.kind} at {c.host}: {exc}") from None
        self._thread = threading.Thread(target=self._libmocap_loop, daemon=True)
        self._thread.start()

    def _natnet_frame(self, frame: Any) -> None:
        for rb in frame.rigid_bodies:
            if rb.id_num == self.cfg.rigid_body_id:
                valid = rb.tracking_valid is not False
                self._put(rb.pos, quat_xyzw_to_matrix(rb.rot), valid)

    def _libmocap_loop(self) -> None:
        while not self._stop:
            self._client.waitForNextFrame()
            rb = self._client.rigidBodies.get(self.cfg.body)
            if rb is not None:
                q = rb.rotation
                self._put(rb.position, quat_xyzw_to_matrix((q.x, q.y, q.z, q.w)), True)

    def close(self) -> None:
        self._stop = True
        if self.cfg.kind == "natnet" and self._client is not None:
            self._client.shutdown()
        self._client = None


class Radios:
    """One cflib Crazyflie per generator: setpoints out, battery and console in."""

    def __init__(self, cfg: RadioConfig, on_console: Callable[[int, str], None] | None = None):
        self.cfg = cfg
        self.cfs: list[Any] = []
        self.battery_v: list[float | None] = [None] * len(cfg.uris)
        self.lost: dict[str, str] = {}
        self.on_console = on_console

    def connect(self) -> None:
        """Open every link (in parallel); a link refused or silent is named."""
        require("cflib")
        logging.getLogger("cflib").setLevel(logging.ERROR)  # no TOC-cache chatter
        crtp = importlib.import_module("cflib.crtp")
        crazyflie = importlib.import_module("cflib.crazyflie")
        crtp.init_drivers()
        events, errors = [], {}
        for i, uri in enumerate(self.cfg.uris):
            cf = crazyflie.Crazyflie(rw_cache=None)
            done = threading.Event()

            def failed(link_uri: str, msg: str, done: threading.Event = done) -> None:
                errors[link_uri] = msg.strip().splitlines()[0] if msg.strip() else "failed"
                done.set()

            def lost(link_uri: str, msg: str) -> None:
                self.lost[link_uri] = msg.strip().splitlines()[0] if msg.strip() else "lost"

            cf.connected.add_callback(lambda _uri, done=done: done.set())
            cf.connection_failed.add_callback(failed)
            cf.connection_lost.add_callback(lost)
            cf.console.receivedChar.add_callback(
                lambda text, i=i: self.on_console(i, text) if self.on_console else None
            )
            cf.open_link(uri)
            self.cfs.append(cf)
            events.append(done)
        deadline = time.monotonic() + self.cfg.connect_timeout_s
        for uri, done in zip(self.cfg.uris, events, strict=True):
            if not done.wait(max(0.0, deadline - time.monotonic())):
                errors.setdefault(uri, f"no answer within {self.cfg.connect_timeout_s:g} s")
        if errors:
            self.close()
            # the first in the rig's order (the links fail in whatever order their threads run)
            uri = next(u for u in self.cfg.uris if u in errors)
            raise RigError(f"radio link {uri} could not be opened: {errors[uri]}")
        for i, cf in enumerate(self.cfs):
            _stop_pings(cf)
            self._log_battery(i, cf)

    def _log_battery(self, i: int, cf: Any) -> None:
        log = importlib.import_module("cflib.crazyflie.log")
        if cf.log.toc is None or cf.log.toc.get_element_by_complete_name(LOG_BATTERY) is None:
            return  # this firmware does not report it
        lc = log.LogConfig(name="battery", period_in_ms=500)
        lc.add_variable(LOG_BATTERY, "float")

        def got(_ts: int, data: dict[str, float], _cfg: Any, i: int = i) -> None:
            self.battery_v[i] = float(data[LOG_BATTERY])

        cf.log.add_config(lc)
        lc.data_received_cb.add_callback(got)
        lc.start()

    def send(self, i: int, roll_deg: float, pitch_deg: float, thrust: int) -> None:
        """Quadcopter i's attitude and thrust setpoint (yaw rate 0: the gimbal holds its yaw)."""
        self.cfs[i].commander.send_setpoint(roll_deg, pitch_deg, 0.0, int(thrust))

    def cut(self) -> None:
        """Zero thrust on every link still open."""
        for cf in self.cfs:
            if cf.link is not None:
                cf.commander.send_setpoint(0.0, 0.0, 0.0, 0)

    def close(self) -> None:
        for cf in self.cfs:
            # closing a link that failed must not mask why it failed
            with contextlib.suppress(Exception):
                _stop_pings(cf)  # (the links that opened before another failed still ping)
                cf.close_link()
        self.cfs = []


def _stop_pings(cf: Any) -> None:
    """Stop cflib's latency pings (10 a second per link, on a thread of their own, started
    when the link connects). The loop does not use them; on a shared radio they take room from
    the setpoints; and a ping that meets a closed socket makes cflib's error callback join the
    ping thread from itself (a RuntimeError traceback on stderr at landing)."""
    stats = getattr(cf, "link_statistics", None)
    if stats is not None:
        stats.stop()


class Servos:
    """The arm's Dynamixel servos in position mode, written and read in one sync packet each,
    by a thread of their own (a serial round trip must not hold up the control loop): the loop
    sets the goals and takes the latest positions read."""

    PERIOD_S = 0.02  # 50 Hz: the positions feed the model's CoM; the goals move smoothly

    def __init__(self, cfg: ServoConfig):
        self.cfg = cfg
        self.ids = [*cfg.ids, cfg.gripper_id]
        self._port: Any = None
        self._goal: tuple[np.ndarray, float] | None = None
        self._present: tuple[np.ndarray, float] | None = None
        self._lock = threading.Lock()
        self._thread: threading.Thread | None = None
        self._stop = False
        self.failed_reads = 0
        self.error: str | None = None  # why the servo thread stopped

    def connect(self) -> None:
        """Open the port, ping every servo and switch its torque on (read back)."""
        sdk = require("dynamixel_sdk")
        c = self.cfg
        port = sdk.PortHandler(c.port)
        try:
            opened = port.openPort()
        except Exception as exc:
            raise RigError(f"servo port {c.port} could not be opened: {exc}") from None
        if not opened or not port.setBaudRate(c.baudrate):
            raise RigError(f"servo port {c.port} could not be opened at {c.baudrate} baud")
        self._port, self._ph = port, sdk.PacketHandler(2.0)
        self._ok = sdk.COMM_SUCCESS
        for i in self.ids:
            _, res, _err = self._ph.ping(port, i)
            if res != self._ok:
                raise RigError(f"servo {i} on {c.port} does not answer a ping")
            self._ph.write1ByteTxRx(port, i, ADDR_TORQUE_ENABLE, 1)
        self._write = sdk.GroupSyncWrite(port, self._ph, ADDR_GOAL_POSITION, 4)
        self._read = sdk.GroupSyncRead(port, self._ph, ADDR_PRESENT_POSITION, 4)
        for i in self.ids:
            self._read.addParam(i)

    def torque_on(self) -> list[int]:
        """The IDs whose torque is not on."""
        off = []
        for i in self.ids:
            value, res, _ = self._ph.read1ByteTxRx(self._port, i, ADDR_TORQUE_ENABLE)
            if res != self._ok or value != 1:
                off.append(i)
        return off

    def _ticks(self, q: np.ndarray, grip_m: float) -> list[int]:
        c = self.cfg
        arm = [
            round(z + d * c.ticks_per_rad * float(v))
            for z, d, v in zip(c.zero_ticks, c.directions, q, strict=True)
        ]
        return [*arm, round(c.gripper_zero_ticks + c.gripper_ticks_per_m * grip_m)]

    def start(self) -> None:
        """Start the thread that writes the goals and reads the positions."""
        self._thread = threading.Thread(target=self._loop, name="servos", daemon=True)
        self._thread.start()

    def _loop(self) -> None:
        while not self._stop:
            t = timebase.now()
            with self._lock:
                goal = self._goal
            try:
                if goal is not None:
                    self._write_now(*goal)
                present = self._read_now()
            except Exception as exc:
                self.error = f"servo port {self.cfg.port}: {exc}"
                return
            with self._lock:
                if present is None:
                    self.failed_reads += 1
                else:
                    self._present = present
            timebase.sleep(self.PERIOD_S - (timebase.now() - t))

    def write(self, q: np.ndarray, grip_m: float) -> None:
        """Set the goal positions of the arm joints (rad) and the gripper's half-opening (m)."""
        with self._lock:
            self._goal = (np.array(q, dtype=float), float(grip_m))

    def read(self) -> tuple[np.ndarray, float] | None:
        """The latest positions read (None before the first)."""
        with self._lock:
            return self._present

    def _write_now(self, q: np.ndarray, grip_m: float) -> None:
        self._write.clearParam()
        for i, t in zip(self.ids, self._ticks(q, grip_m), strict=True):
            t = max(0, min(4095, t))
            self._write.addParam(i, list(int(t).to_bytes(4, "little", signed=True)))
        self._write.txPacket()

    def _read_now(self) -> tuple[np.ndarray, float] | None:
        """Present positions: the arm joints (rad) and the gripper (m); None if a read failed."""
        if self._read.txRxPacket() != self._ok:
            return None
        c = self.cfg
        raw = [self._read.getData(i, ADDR_PRESENT_POSITION, 4) for i in self.ids]
        q = np.array(
            [
                (r - z) / (d * c.ticks_per_rad)
                for r, z, d in zip(raw[:-1], c.zero_ticks, c.directions, strict=True)
            ]
        )
        return q, (raw[-1] - c.gripper_zero_ticks) / c.gripper_ticks_per_m

    def stop(self) -> None:
        """Stop the servo thread (the port stays open)."""
        self._stop = True
        if self._thread is not None:
            self._thread.join(timeout=1.0)
            self._thread = None

    def close(self) -> None:
        self.stop()
        if self._port is not None:
            self._port.closePort()
            self._port = None
