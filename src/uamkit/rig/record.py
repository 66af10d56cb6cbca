"""The flight log as MCAP (JSON messages with JSON schemas: Foxglove opens it as it is).

Written as it flies into ``flight.mcap.partial`` and renamed to ``flight.mcap`` when the flight
ends, so a log that is there is whole, and one cut short by a crash is still readable up to
its last chunk. The control loop only queues messages; a thread of its own encodes and writes
them in small chunks (a 1 MB chunk's flush stalled the loop by 70 ms).
"""

from __future__ import annotations

import json
import os
import queue
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from uamkit.rig.links import require
from uamkit.spatial import matrix_to_xyz_intrinsic, quat_wxyz

CHUNK_BYTES = 64 * 1024
# channel -> the JSON schema of its messages (every field a number, a list of numbers or text)
CHANNELS: dict[str, dict[str, str]] = {
    "/mocap/pose": {
        "t": "number",
        "position": "array",
        "quaternion_wxyz": "array",
        "age_s": "number",
    },
    "/reference": {"t": "number", "position": "array", "rpy": "array", "arm": "array"},
    "/allocation": {
        "t": "number",
        "wrench": "array",
        "thrust_n": "array",
        "alpha": "array",
        "beta": "array",
    },
    "/setpoints": {"t": "number", "roll_deg": "array", "pitch_deg": "array", "thrust": "array"},
    "/servos": {"t": "number", "goal": "array", "present": "array", "gripper_goal_m": "number"},
    "/grasp": {"t": "number", "object": "string", "offset_tcp_m": "array"},
    "/battery": {"t": "number", "volts": "array"},
    "/console": {"t": "number", "quadcopter": "number", "text": "string"},
    "/watchdog": {"t": "number", "event": "string", "detail": "string", "mode": "string"},
    "/replan": {
        "t": "number",
        "t_plan": "number",
        "segment": "number",
        "outcome": "string",
        "margin_m": "number",
        "compute_s": "number",
        "reason": "string",
    },
    "/timing": {
        "t": "number",
        "tick": "number",
        "late_s": "number",
        "period_s": "number",
        "work_s": "number",
    },
}


class FlightLog:
    """An MCAP file with one channel per kind of message."""

    def __init__(self, path: Path):
        writer_mod = require("mcap.writer")
        self.path = path
        self.partial = path.with_name(path.name + ".partial")
        self.stream = open(self.partial, "wb")  # noqa: SIM115 - closed in close()
        self.writer = writer_mod.Writer(
            self.stream, chunk_size=CHUNK_BYTES, compression=writer_mod.CompressionType.NONE
        )
        self.writer.start(profile="", library="uamkit")
        self.ids: dict[str, int] = {}
        for topic, fields in CHANNELS.items():
            schema = {
                "type": "object",
                "properties": {k: {"type": v} for k, v in fields.items()},
            }
            sid = self.writer.register_schema(
                topic.strip("/").replace("/", "."), "jsonschema", json.dumps(schema).encode()
            )
            self.ids[topic] = self.writer.register_channel(topic, "json", sid)
        self.counts = dict.fromkeys(CHANNELS, 0)
        self.queue: queue.SimpleQueue[tuple[str, int, dict[str, Any]] | None] = queue.SimpleQueue()
        self.thread = threading.Thread(target=self._drain, name="flight-log", daemon=True)
        self.thread.start()

    def write(self, topic: str, message: dict[str, Any]) -> None:
        """Queue one message on ``topic``, stamped now."""
        self.queue.put((topic, time.time_ns(), message))

    def _drain(self) -> None:
        while (item := self.queue.get()) is not None:
            topic, ns, message = item
            data = json.dumps(message, default=_plain).encode()
            self.writer.add_message(self.ids[topic], ns, data, ns, self.counts[topic])
            self.counts[topic] += 1

    def close(self) -> Path:
        """Write what is queued, finish the file and give it its name."""
        self.queue.put(None)
        self.thread.join()
        self.writer.finish()
        self.stream.close()
        os.replace(self.partial, self.path)
        return self.path


def _plain(x: Any) -> Any:
    """Arrays as lists; anything else JSON cannot hold, as its text."""
    if hasattr(x, "tolist"):
        return x.tolist()
    return str(x)


def read_log(path: Path) -> dict[str, list[dict[str, Any]]]:
    """Every message of a flight log by topic (for tests and reports)."""
    reader_mod = require("mcap.reader")
    out: dict[str, list[dict[str, Any]]] = {}
    with open(path, "rb") as f:
        reader = reader_mod.make_reader(f)
        for _schema, channel, message in reader.iter_messages():
            out.setdefault(channel.topic, []).append(json.loads(message.data))
    return out


def write_pose(log: FlightLog, now: float, pose: Any) -> None:
    """A motion-capture frame as the remote PC took it at ``now`` (its age)."""
    w, x, y, z = quat_wxyz(pose.R)
    log.write(
        "/mocap/pose",
        {"t": now, "position": pose.p, "quaternion_wxyz": [w, x, y, z], "age_s": now - pose.t},
    )


def write_tick(
    log: FlightLog,
    now: float,
    commands: Any,
    reference: Any,
    setpoints: list[tuple[float, float, int]],
    q_M: np.ndarray,
) -> None:
    """One tick's commands (:class:`~uamkit.sim.core.Commands`) toward ``reference`` (a
    :class:`~uamkit.control.vehicle.FlightReference`): the wrench and its allocation, each
    quadcopter's (roll, pitch, thrust command) setpoint, the reference, and the servos'
    goals against their present positions ``q_M`` (the gripper last)."""
    cmd = commands.allocation.command
    arm = commands.arm_q[:-1]
    log.write(
        "/allocation",
        {
            "t": now,
            "wrench": commands.wrench,
            "thrust_n": cmd.thrust,
            "alpha": cmd.alpha,
            "beta": cmd.beta,
        },
    )
    rolls, pitches, thrusts = (list(x) for x in zip(*setpoints, strict=True))
    log.write("/setpoints", {"t": now, "roll_deg": rolls, "pitch_deg": pitches, "thrust": thrusts})
    rpy = matrix_to_xyz_intrinsic(reference.R)
    log.write("/reference", {"t": now, "position": reference.p, "rpy": rpy, "arm": arm})
    log.write(
        "/servos",
        {"t": now, "goal": arm, "present": q_M[:-1], "gripper_goal_m": commands.gripper_m},
    )
