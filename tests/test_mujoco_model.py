"""The MuJoCo model is generated from the same parameters and agrees with Pinocchio."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from conftest import random_arm
from uamkit.dynamics import VehicleDynamics
from uamkit.models.mjcf import platform_spec, rotor_actuator_name


@pytest.fixture(scope="module")
def mj():
    model = platform_spec().compile()
    return model, mujoco.MjData(model)


def _mujoco_mass_properties(model, data):
    """Mass, CoM and inertia about the base origin in the base frame, summed over MuJoCo bodies."""
    base = model.body("base_link").id
    R_WB = data.xmat[base].reshape(3, 3)
    p_WB = data.xpos[base]
    m_tot, first, J = 0.0, np.zeros(3), np.zeros((3, 3))
    for b in range(1, model.nbody):
        m = model.body_mass[b]
        c = R_WB.T @ (data.xipos[b] - p_WB)
        R = R_WB.T @ data.ximat[b].reshape(3, 3)
        Ic = R @ np.diag(model.body_inertia[b]) @ R.T
        m_tot += m
        first += m * c
        J += Ic + m * (c @ c * np.eye(3) - np.outer(c, c))
    return m_tot, first / m_tot, J


def test_models_agree_on_mass_com_inertia(platform, mj, rng):
    """Pinocchio and MuJoCo give the same mass, CoM and inertia at several arm poses."""
    model, data = mj
    vd = VehicleDynamics(platform)
    for _ in range(6):
        q_M = random_arm(platform, rng)
        mujoco.mj_resetData(model, data)
        for name, value in zip(platform.arm_joint_names, q_M, strict=True):
            data.joint(name).qpos = value
        data.joint("gripper_right").qpos = q_M[-1]
        mujoco.mj_forward(model, data)
        m, c, J = _mujoco_mass_properties(model, data)
        props = vd.mass_properties(q_M)
        assert m == pytest.approx(props.mass_kg, abs=1e-5)
        np.testing.assert_allclose(c, props.com_B_m, atol=1e-6)
        np.testing.assert_allclose(J, props.inertia_B_kgm2, atol=1e-8)


def test_sixteen_rotors_eight_passive_gimbals(mj):
    """16 rotor actuators limited to [0, 2.6] N with motor lag; gimbal joints have no actuator."""
    model, _ = mj
    rotors = [model.actuator(rotor_actuator_name(i, k)) for i in range(4) for k in range(4)]
    assert len(rotors) == 16
    for a in rotors:
        np.testing.assert_allclose(a.ctrlrange, [0.0, 2.6])
        assert a.dyntype[0] == mujoco.mjtDyn.mjDYN_FILTEREXACT
    driven = {
        model.actuator(i).trnid[0] for i in range(model.nu) if model.actuator(i).trntype[0] == 0
    }
    gimbals = [model.joint(f"generator_{i}_{ax}").id for i in range(4) for ax in ("tilt", "twist")]
    assert not driven & set(gimbals)


def test_hover_holds_and_free_fall_is_g(mj):
    """Level, each generator giving m g / 4 up: stays put for 1 s; no thrust: falls at g."""
    model, data = mj
    mujoco.mj_resetData(model, data)
    per_rotor = 1.21 * 9.81 / 16
    data.ctrl[:16] = per_rotor
    data.act[:16] = per_rotor  # motors already spun up
    for name in ("arm_joint_1", "arm_joint_2", "arm_joint_3"):
        data.actuator(name).ctrl = 0.0
    mujoco.mj_forward(model, data)
    p0 = data.body("base_link").xpos.copy()
    for _ in range(int(1.0 / model.opt.timestep)):
        mujoco.mj_step(model, data)
    assert np.linalg.norm(data.body("base_link").xpos - p0) < 1e-3
    np.testing.assert_allclose(data.body("base_link").xmat.reshape(3, 3), np.eye(3), atol=1e-3)

    mujoco.mj_resetData(model, data)
    mujoco.mj_forward(model, data)
    z0 = data.body("base_link").xpos[2]
    t = 0.3
    for _ in range(int(t / model.opt.timestep)):
        mujoco.mj_step(model, data)
    drop = z0 - data.body("base_link").xpos[2]
    assert drop == pytest.approx(0.5 * 9.81 * t**2, rel=0.01)
    assert data.qvel[2] == pytest.approx(-9.81 * t, rel=0.01)


def test_joint_limits_are_in_radians(mj, platform):
    """MuJoCo gets the same joint ranges as the URDF (its compiler defaults to degrees); the
    tilting gimbals, with a full turn of range, are continuous and unlimited in both."""
    model, _ = mj
    for name in ("arm_joint_1", "arm_joint_3", "generator_2_twist"):
        j = platform.tree.joint(name)
        np.testing.assert_allclose(model.joint(name).range, [j.lower, j.upper])
        assert model.jnt_limited[model.joint(name).id]
    for i in range(4):
        assert platform.tree.joint(f"generator_{i}_tilt").type == "continuous"
        assert not model.jnt_limited[model.joint(f"generator_{i}_tilt").id]
