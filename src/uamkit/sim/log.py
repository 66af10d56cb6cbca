"""The closed loop's log: time series at the remote-PC rate (``timeseries.npz``)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import mujoco
import numba
import numpy as np

from uamkit.control.allocation.base import GeneratorCommand
from uamkit.models.platform import VIRTUAL_BASE_JOINTS
from uamkit.records import compiled
from uamkit.sim.reference import FlightSamples
from uamkit.spatial import matrix_to_xyz_intrinsic, rotation_angle


@dataclass(frozen=True, eq=False)
class SimLog:
    """Time series at the remote-PC rate (the columns of ``timeseries.npz``, see
    ``uamkit.sim.run``)."""

    t: np.ndarray  # (K,)
    reference: np.ndarray  # (K, n) planning joints: base x y z roll pitch yaw, then q_M
    state: np.ndarray  # (K, n) the same, measured (true state)
    position_error: np.ndarray  # (K,) m
    attitude_error: np.ndarray  # (K,) rad
    thrust_cmd: np.ndarray  # (K, 4) N
    alpha_cmd: np.ndarray  # (K, 4) rad
    beta_cmd: np.ndarray  # (K, 4) rad
    alpha: np.ndarray  # (K, 4) rad, gimbal angles reached
    beta: np.ndarray  # (K, 4)
    rotor_thrust: np.ndarray  # (K, 16) N, after the motor lag, the plant's gains and faults
    rotor_saturated: np.ndarray  # (K, 16) bool
    segment: np.ndarray  # (K,) index of the plan segment
    interference_loss: np.ndarray  # (K, 4) share of each generator's thrust lost to downwash
    interference_share: np.ndarray  # (K,) share of all thrust lost to downwash
    wind: np.ndarray  # (K, 3) m/s, the wind (world frame) at the platform


# the raw row of one remote-PC tick (LogBuffer.raw): name, width
_RAW = (
    ("t", 1),
    ("p", 3),
    ("R", 9),
    ("arm", 0),
    ("position_error", 1),
    ("thrust_cmd", 4),
    ("alpha_cmd", 4),
    ("beta_cmd", 4),
    ("gimbal", 8),
    ("rotor_thrust", 16),
    ("rotor_saturated", 16),
    ("interference_loss", 4),
    ("interference_share", 1),
    ("wind", 3),
)


class LogSources(NamedTuple):
    """Where a log row is read in MuJoCo's arrays: the body, the arm's and the gimbals' qpos
    addresses, the rotor actuators and the actuators' gears."""

    base: int
    arm_q: np.ndarray
    gimbal_q: np.ndarray
    rotors: np.ndarray
    gear: np.ndarray


class LogBuffer:
    """The :class:`SimLog` columns of every remote-PC tick. A tick records what it measured
    into one raw row (one compiled call); what follows from it (roll-pitch-yaw, attitude error)
    and what the reference already holds (its joints and segments) are filled in at
    :meth:`finish`, all rows at once."""

    def __init__(self, rows: int, n_joints: int, sources: LogSources):
        self.n_joints = n_joints
        self.sources = sources
        n_arm = n_joints - len(VIRTUAL_BASE_JOINTS)
        self.slices: dict[str, slice] = {}
        at = 0
        for name, width in _RAW:
            width = n_arm if name == "arm" else width
            self.slices[name] = slice(at, at + width)
            at += width
        self.raw = np.zeros((rows, at))
        self.refs: FlightSamples | None = None
        self.rows = 0

    def record(
        self,
        k: int,
        t: float,
        refs: FlightSamples,
        d: mujoco.MjData,
        cmd: GeneratorCommand,
        clipped: np.ndarray,
        loss: np.ndarray,
        wind: np.ndarray,
    ) -> float:
        """Row ``k``: the true state (the :class:`LogSources`' body and joints), the commands,
        the rotors' thrusts (scaled by their effectiveness: mismatch, faults, downwash) and
        which were ``clipped``, the downwash ``loss`` (per generator, then lost and total
        thrust) and the ``wind``; returns the position error (m)."""
        self.refs = refs
        self.rows = k + 1
        mj = (d.xpos, d.xmat, d.qpos, d.actuator_force)
        commands = (cmd.thrust, cmd.alpha, cmd.beta)
        return _RECORD(
            self.raw[k], t, mj, self.sources, commands, clipped.ravel(), loss, wind, refs.p[k]
        )

    def finish(self) -> SimLog:
        """The log of the rows recorded."""
        n, sl = self.rows, self.slices
        raw = self.raw[:n]

        def col(name: str) -> np.ndarray:
            c = raw[:, sl[name]]
            return c[:, 0].copy() if c.shape[1] == 1 else c.copy()

        R = raw[:, sl["R"]].reshape(n, 3, 3)
        state = np.zeros((n, self.n_joints))
        state[:, :3] = raw[:, sl["p"]]
        state[:, 3:6] = _xyz_intrinsic(R)
        state[:, len(VIRTUAL_BASE_JOINTS) :] = raw[:, sl["arm"]]
        if self.refs is not None and n:
            reference, segment = self.refs.q[:n].copy(), self.refs.segment[:n].copy()
            attitude = rotation_angle(self.refs.R[:n], R)
        else:
            reference, segment, attitude = np.zeros_like(state), np.zeros(n, int), np.zeros(n)
        gimbal = raw[:, sl["gimbal"]]
        return SimLog(
            t=col("t"),
            reference=reference,
            state=state,
            position_error=col("position_error"),
            attitude_error=attitude,
            thrust_cmd=col("thrust_cmd"),
            alpha_cmd=col("alpha_cmd"),
            beta_cmd=col("beta_cmd"),
            alpha=gimbal[:, 0::2].copy(),
            beta=gimbal[:, 1::2].copy(),
            rotor_thrust=col("rotor_thrust"),
            rotor_saturated=col("rotor_saturated") > 0.5,
            segment=segment.astype(int),
            interference_loss=col("interference_loss"),
            interference_share=col("interference_share"),
            wind=col("wind"),
        )


_F1, _I1 = numba.float64[::1], numba.int64[::1]
_MJ_T = numba.types.Tuple((numba.float64[:, ::1], numba.float64[:, ::1], _F1, _F1))
_SOURCES_T = numba.typeof(LogSources(0, *(np.zeros(1, np.int64),) * 3, np.zeros((1, 1))))


@numba.njit(
    numba.float64(
        _F1,
        numba.float64,
        _MJ_T,
        _SOURCES_T,
        numba.types.UniTuple(_F1, 3),
        numba.boolean[::1],
        _F1,
        _F1,
        _F1,
    ),
    cache=True,
)
def _record_row(row, t, mj, src, cmd, clipped, loss, wind, ref_p):
    """One raw row in :data:`_RAW`'s order from MuJoCo's ``mj`` = (xpos, xmat, qpos, actuator
    forces) read where the :class:`LogSources` say, the commands ``cmd`` = (thrust, alpha,
    beta), the ``clipped`` rotors, the downwash ``loss`` and the ``wind``; returns the
    position error to the reference position ``ref_p``."""
    xpos, xmat, qpos, act_force = mj
    base, arm_q, gimbal_q, rotors, gear = src
    thrust, alpha, beta = cmd
    row[0] = t
    err = 0.0
    for i in range(3):
        row[1 + i] = xpos[base, i]
        err += (ref_p[i] - xpos[base, i]) ** 2
    for i in range(9):
        row[4 + i] = xmat[base, i]
    at = 13
    for i in range(arm_q.shape[0]):
        row[at + i] = qpos[arm_q[i]]
    at += arm_q.shape[0]
    err = math.sqrt(err)
    row[at] = err
    at += 1
    for vec in (thrust, alpha, beta):
        for i in range(vec.shape[0]):
            row[at + i] = vec[i]
        at += vec.shape[0]
    for i in range(gimbal_q.shape[0]):
        row[at + i] = qpos[gimbal_q[i]]
    at += gimbal_q.shape[0]
    for i in range(rotors.shape[0]):  # the force after the motor lag, times the rotor's gain
        row[at + i] = act_force[rotors[i]] * gear[rotors[i], 2]
    at += rotors.shape[0]
    for i in range(clipped.shape[0]):
        row[at + i] = 1.0 if clipped[i] else 0.0
    at += clipped.shape[0]
    n = loss.shape[0] - 2
    for i in range(n):
        row[at + i] = loss[i]
    at += n
    row[at] = loss[n] / loss[n + 1] if loss[n + 1] > 1e-9 else 0.0
    for i in range(3):
        row[at + 1 + i] = wind[i]
    return err


_RECORD = compiled(_record_row)  # without numba's dispatch (uamkit.records.compiled)


def _xyz_intrinsic(R: np.ndarray) -> np.ndarray:
    """:func:`uamkit.spatial.matrix_to_xyz_intrinsic` of every rotation in ``R`` (K, 3, 3)."""
    return np.array([matrix_to_xyz_intrinsic(r) for r in R]).reshape(len(R), 3)
