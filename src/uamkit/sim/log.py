"""The closed loop's log: time series at the remote-PC rate (``timeseries.npz``)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from uamkit.control.allocation.base import GeneratorCommand
from uamkit.models.platform import VIRTUAL_BASE_JOINTS
from uamkit.sim.reference import FlightSamples
from uamkit.spatial import matrix_to_xyz_intrinsic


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


class LogBuffer:
    """The :class:`SimLog` columns, preallocated for every remote-PC tick."""

    def __init__(self, rows: int, n_joints: int):
        z = np.zeros
        self.cols: dict[str, np.ndarray] = {
            "t": z(rows),
            "reference": z((rows, n_joints)),
            "state": z((rows, n_joints)),
            "position_error": z(rows),
            "attitude_error": z(rows),
            "thrust_cmd": z((rows, 4)),
            "alpha_cmd": z((rows, 4)),
            "beta_cmd": z((rows, 4)),
            "alpha": z((rows, 4)),
            "beta": z((rows, 4)),
            "rotor_thrust": z((rows, 16)),
            "rotor_saturated": z((rows, 16), dtype=bool),
            "segment": z(rows, dtype=int),
            "interference_loss": z((rows, 4)),
            "interference_share": z(rows),
            "wind": z((rows, 3)),
        }
        self.rows = 0

    def record(
        self,
        k: int,
        t: float,
        refs: FlightSamples,
        d: mujoco.MjData,
        base: int,
        R_true: np.ndarray,
        arm_q: slice | np.ndarray,
        cmd: GeneratorCommand,
        gimbal_q: slice | np.ndarray,
        rotor_ctrl: slice | np.ndarray,
        clipped: np.ndarray,
    ) -> float:
        """Row ``k``: the reference and the true state; returns the position error (m)."""
        c = self.cols
        p = d.xpos[base]
        c["t"][k] = t
        c["reference"][k] = refs.q[k]
        row = c["state"][k]
        row[:3] = p
        row[3:6] = matrix_to_xyz_intrinsic(R_true)
        row[len(VIRTUAL_BASE_JOINTS) :] = d.qpos[arm_q]
        err = float(np.linalg.norm(refs.p[k] - p))
        c["position_error"][k] = err
        E = refs.R[k].T @ R_true
        c["attitude_error"][k] = math.acos(
            min(max((E[0, 0] + E[1, 1] + E[2, 2] - 1) / 2, -1.0), 1.0)
        )
        c["thrust_cmd"][k] = cmd.thrust
        c["alpha_cmd"][k] = cmd.alpha
        c["beta_cmd"][k] = cmd.beta
        gim = d.qpos[gimbal_q]
        c["alpha"][k] = gim[0::2]
        c["beta"][k] = gim[1::2]
        c["rotor_thrust"][k] = d.actuator_force[rotor_ctrl]
        c["rotor_saturated"][k] = clipped.ravel()
        c["segment"][k] = refs.segment[k]
        self.rows = k + 1
        return err

    def record_environment(
        self, k: int, loss: np.ndarray, wind: np.ndarray, rotor_gain: np.ndarray
    ) -> None:
        """Row ``k``'s downwash losses (per generator, then lost and total thrust) and wind;
        the rotors' thrusts scaled by their effectiveness (mismatch, faults, downwash)."""
        c = self.cols
        c["rotor_thrust"][k] *= rotor_gain
        n = len(loss) - 2
        c["interference_loss"][k] = loss[:n]
        c["interference_share"][k] = loss[n] / loss[n + 1] if loss[n + 1] > 1e-9 else 0.0
        c["wind"][k] = wind

    def finish(self) -> SimLog:
        """The log of the rows recorded."""
        return SimLog(**{name: col[: self.rows].copy() for name, col in self.cols.items()})
