"""The closed loop's compiled steps on MuJoCo's arrays, and the named bundles they take.

Each kernel takes a few bundles instead of a long list of arrays: :class:`MjArrays` (MuJoCo's
state and command arrays, views made once per run), :class:`LoopIndex` (where the gimbals,
rotors and arm sit in them), :class:`OnboardState` and :class:`ArmState` (what the onboard
and arm loops keep and measure) and :data:`LOOP_STEP` (the loops' periods, gravity and the
body). The gimbal PID's constants are :data:`uamkit.control.onboard.GIMBAL_STEP`, the arm's
gains :data:`uamkit.control.arm.ARM_GAINS`.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np

from uamkit.control.arm import ARM_GAINS_T, desired_acceleration_into
from uamkit.control.onboard import GIMBAL_STEP_T, gimbal_step
from uamkit.records import bundle

F8, I8 = numba.float64, numba.int64
F1, F2, I1 = F8[::1], F8[:, ::1], I8[::1]


class MjArrays(NamedTuple):
    """MuJoCo's arrays the low-level loops read and write (views into its data)."""

    qpos: np.ndarray
    qvel: np.ndarray
    ctrl: np.ndarray
    xmat: np.ndarray  # (nbody, 9)


class LoopIndex(NamedTuple):
    """Where the low-level loops read and write: qpos and qvel addresses of the gimbals'
    joints (alpha, beta by generator) and the arm's (its joints, then the gripper), and the
    rotor actuators (by generator, then rotor)."""

    gimbal_q: np.ndarray
    gimbal_v: np.ndarray
    rotors: np.ndarray
    arm_q: np.ndarray
    arm_v: np.ndarray


class OnboardState(NamedTuple):
    """The quadcopters' onboard loops: the PID integrals (n, 2), the mixer's inverse, and what
    a step writes: rotor thrusts and clipped flags (n, 4), the estimated angles and rates (n, 2)."""

    integral: np.ndarray
    M_inv: np.ndarray
    rotor: np.ndarray
    clipped: np.ndarray
    angle: np.ndarray
    rate: np.ndarray


class ArmState(NamedTuple):
    """The arm loop: eq. (16)'s integral, and what a step measures and wants: the encoders'
    q and qd, the desired acceleration, gravity in the body frame."""

    integral: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    gravity: np.ndarray


# the loops' periods (s), gravity (m/s^2) and the body whose frame the arm hangs from
LOOP_STEP, LOOP_STEP_T = bundle("dt_onboard", "dt_arm", "gravity", ("base", np.int64))


_a1, _a2 = np.zeros(1), np.zeros((1, 1))
MJ_T = numba.typeof(MjArrays(_a1, _a1, _a1, _a2))
INDEX_T = numba.typeof(LoopIndex(*(np.zeros(1, np.int64),) * 5))
ONBOARD_T = numba.typeof(OnboardState(_a2, _a2, _a2, np.zeros((1, 1), bool), _a2, _a2))
ARM_T = numba.typeof(ArmState(*(_a1,) * 5))
REF_T = numba.types.UniTuple(F1, 3)  # the arm's reference: q_r, qd_r, qdd_r


@numba.njit(I8(MJ_T, INDEX_T, F1, F1, F2, ONBOARD_T, GIMBAL_STEP_T, LOOP_STEP_T), cache=True)
def onboard_step(mj, idx, noise, thrust, angles, s, step, loop):
    """The quadcopters' onboard period on MuJoCo's arrays: the gimbal angles and rates as
    estimated (true plus ``noise``), :func:`uamkit.control.onboard.gimbal_step`, the rotor
    thrusts written into ``ctrl``; returns how many rotors were clipped."""
    n = s.angle.shape[0]
    for k in range(2 * n):
        s.angle[k // 2, k % 2] = mj.qpos[idx.gimbal_q[k]] + noise[k]
        s.rate[k // 2, k % 2] = mj.qvel[idx.gimbal_v[k]] + noise[2 * n + k]
    dt = loop[0].dt_onboard
    gimbal_step(thrust, angles, s.angle, s.rate, s.integral, step, dt, s.M_inv, s.rotor, s.clipped)
    count = 0
    per = s.rotor.shape[1]
    for i in range(n):
        for r in range(per):
            mj.ctrl[idx.rotors[i * per + r]] = s.rotor[i, r]
            count += s.clipped[i, r]
    return count


@numba.njit(numba.void(MJ_T, INDEX_T, F1, REF_T, ARM_T, ARM_GAINS_T, LOOP_STEP_T), cache=True)
def arm_measure(mj, idx, noise, ref, a, gains, loop):
    """The arm's encoders (true plus ``noise`` on the revolute joints; the gripper as is), eq.
    (16)'s desired acceleration on them (:func:`uamkit.control.arm.desired_acceleration_into`)
    and gravity in the body frame (-g times the world's z axis seen from the body, R^T z)."""
    for k in range(idx.arm_q.shape[0]):
        a.q[k] = mj.qpos[idx.arm_q[k]] + (noise[k] if k < noise.shape[0] else 0.0)
        a.qd[k] = mj.qvel[idx.arm_v[k]]
    c = loop[0]
    q_r, qd_r, qdd_r = ref
    desired_acceleration_into(q_r, qd_r, qdd_r, a.q, a.qd, a.integral, gains, c.dt_arm, a.qdd)
    for i in range(3):
        a.gravity[i] = -c.gravity * mj.xmat[c.base, 6 + i]


@numba.njit(
    I8(
        MJ_T,
        INDEX_T,
        F1,
        F1,
        F1,
        F2,
        REF_T,
        ONBOARD_T,
        GIMBAL_STEP_T,
        ARM_T,
        ARM_GAINS_T,
        LOOP_STEP_T,
    ),
    cache=True,
)
def low_level_step(mj, idx, noise_onboard, noise_arm, thrust, angles, ref, s, step, a, gains, loop):
    """:func:`onboard_step` and :func:`arm_measure` in one call (when both loops run in the
    same stride); returns how many rotors were clipped."""
    count = onboard_step(mj, idx, noise_onboard, thrust, angles, s, step, loop)
    arm_measure(mj, idx, noise_arm, ref, a, gains, loop)
    return count


@numba.njit(numba.types.Tuple((F1, F2, F1, F1))(F2, F2, F1, I8, I8, F1), cache=True)
def mocap_sample(xpos, xmat, qvel, base, free_v, n):
    """A motion-capture sample (position, attitude, velocity, body rate) of body ``base``:
    the truth with the noise ``n`` added (the attitude's as a rotation vector, turned into a
    rotation by Rodrigues' formula and applied in the body frame: R exp([n]x))."""
    p = np.empty(3)
    v = np.empty(3)
    w = np.empty(3)
    for i in range(3):
        p[i] = xpos[base, i] + n[i]
        v[i] = qvel[free_v + i] + n[6 + i]
        w[i] = qvel[free_v + 3 + i] + n[9 + i]
    x, y, z = n[3], n[4], n[5]
    th = math.sqrt(x * x + y * y + z * z)
    if th > 1e-12:
        a, b = math.sin(th) / th, (1.0 - math.cos(th)) / (th * th)
    else:
        a, b = 1.0, 0.5
    E = np.array(
        [
            [1.0 - b * (y * y + z * z), -a * z + b * x * y, a * y + b * x * z],
            [a * z + b * x * y, 1.0 - b * (x * x + z * z), -a * x + b * y * z],
            [-a * y + b * x * z, a * x + b * y * z, 1.0 - b * (x * x + y * y)],
        ]
    )
    R = np.zeros((3, 3))
    for i in range(3):
        for j in range(3):
            for k in range(3):
                R[i, j] += xmat[base, 3 * i + k] * E[k, j]
    return p, R, v, w


@numba.njit(numba.types.Tuple((F1, F2))(F1, F1, F1, F1), cache=True)
def noisy_command(thrust, alpha, beta, n):
    """The generator commands as they reach the platform: thrusts (n,) and angles (n, 2) with
    the communication noise ``n`` = [thrusts (n), angles (2n, alpha and beta by generator)]."""
    k = thrust.shape[0]
    out_t = np.empty(k)
    out_a = np.empty((k, 2))
    for i in range(k):
        out_t[i] = thrust[i] + n[i]
        out_a[i, 0] = alpha[i] + n[k + 2 * i]
        out_a[i, 1] = beta[i] + n[k + 2 * i + 1]
    return out_t, out_a


@numba.njit(numba.void(F1, F1, F1, I1, I8, F8), cache=True)
def arm_apply(tau, effort, ctrl, arm_ctrl, grip, grip_target):
    """The arm's torques saturated at the motors' limits, and the gripper servo's target,
    written into ``ctrl``."""
    for k in range(arm_ctrl.shape[0]):
        ctrl[arm_ctrl[k]] = min(max(tau[k], -effort[k]), effort[k])
    ctrl[grip] = grip_target
