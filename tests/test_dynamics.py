"""Sec. III dynamics: eq. (1) mass properties, eq. (2) wrench map, eq. (3) arm dynamics."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from conftest import random_arm
from uamkit.dynamics import (
    ManipulatorDynamics,
    VehicleDynamics,
    generator_angles,
    generator_force,
    generator_rotation,
    wrench,
    wrench_jacobians,
    wrench_matrix,
)
from uamkit.spatial import rpy_to_matrix


def test_inertia_and_com_are_the_sum_of_the_bodies(platform, rng):
    """J(q_M), c(q_M) (from the floating-base CRBA) equal every body's spatial inertia moved into
    the body frame and summed, on the fixed-base model, at many poses."""
    vd = VehicleDynamics(platform)
    model = platform.model
    data = model.createData()
    for _ in range(25):
        q_M = random_arm(platform, rng)
        props = vd.mass_properties(q_M)
        pin.forwardKinematics(model, data, platform.configuration(q_M))
        total = pin.Inertia(model.inertias[0])
        for i in range(1, model.njoints):
            total += data.oMi[i].act(model.inertias[i])
        assert props.mass_kg == pytest.approx(total.mass, abs=1e-12)
        np.testing.assert_allclose(props.com_B_m, total.lever, atol=1e-12)
        np.testing.assert_allclose(props.inertia_B_kgm2, total.matrix()[3:, 3:], atol=1e-12)
        np.testing.assert_allclose(props.inertia_B_kgm2, props.inertia_B_kgm2.T, atol=0)


def test_com_moves_with_the_arm(platform):
    """Swinging joint I forward moves the CoM forward (x) and keeps the mass."""
    vd = VehicleDynamics(platform)
    q = platform.neutral_arm()
    c0 = vd.mass_properties(q).com_B_m
    q[0] = -1.0  # about +y: the arm swings toward +x when the angle is negative
    c1 = vd.mass_properties(q).com_B_m
    assert abs(c1[0] - c0[0]) > 1e-3
    assert vd.mass_properties(q).mass_kg == pytest.approx(1.21)


def test_gravity_torque_is_com_cross_weight(platform, rng):
    """tau_g = c x (R^T m g) and vanishes when the CoM is under the centre in level flight."""
    vd = VehicleDynamics(platform)
    q0 = platform.neutral_arm()
    np.testing.assert_allclose(vd.gravity_torque(q0, np.eye(3)), 0.0, atol=1e-12)
    for _ in range(10):
        q_M = random_arm(platform, rng)
        R = rpy_to_matrix(rng.uniform(-np.pi, np.pi, 3))
        props = vd.mass_properties(q_M)
        # independent: sum of every body's own gravity moment from Pinocchio's CoM per subtree
        data = platform.model.createData()
        pin.centerOfMass(platform.model, data, platform.configuration(q_M))
        com = data.com[0]
        # fixed-base centerOfMass leaves out the root link's mass: add it back
        m_root = platform.model.inertias[0].mass
        c_root = platform.model.inertias[0].lever
        m_rest = props.mass_kg - m_root
        c_all = (m_rest * com + m_root * c_root) / props.mass_kg
        expected = np.cross(c_all, R.T @ np.array([0, 0, -props.mass_kg * 9.81]))
        np.testing.assert_allclose(vd.gravity_torque(q_M, R), expected, atol=1e-12)


def test_hover_accelerations_are_zero(platform):
    """Eq. (1): with u = [R^T m g z; 0] and the CoM under the centre, nothing accelerates."""
    vd = VehicleDynamics(platform)
    q = platform.neutral_arm()
    u = np.array([0, 0, vd.mass_kg * 9.81, 0, 0, 0])
    a, dw = vd.accelerations(q, np.eye(3), np.zeros(3), u)
    np.testing.assert_allclose(a, 0.0, atol=1e-12)
    np.testing.assert_allclose(dw, 0.0, atol=1e-12)


def test_wrench_map_is_sum_of_forces_and_moments(platform, rng):
    """u = [J_v; J_omega] T = W F = sum of f_i and d_i x f_i; W has rank 6."""
    d = platform.params.generator_positions_m()
    psi = np.array(platform.params.generator.yaw_offsets_rad)
    W = wrench_matrix(d)
    assert W.shape == (6, 12)
    assert np.linalg.matrix_rank(W) == 6
    for _ in range(20):
        a, b = rng.uniform(-np.pi, np.pi, 4), rng.uniform(-np.pi / 2, np.pi / 2, 4)
        T = rng.uniform(0, 10.4, 4)
        forces = [generator_force(psi[i], a[i], b[i], T[i]) for i in range(4)]
        direct = np.concatenate([sum(forces), sum(np.cross(d[i], forces[i]) for i in range(4))])
        np.testing.assert_allclose(wrench(d, psi, T, a, b), direct, atol=1e-12)
        np.testing.assert_allclose(W @ np.concatenate(forces), direct, atol=1e-12)
        Jv, Jw = wrench_jacobians(d, psi, a, b)
        np.testing.assert_allclose(np.vstack([Jv, Jw]) @ T, direct, atol=1e-12)


def test_generator_force_matches_its_kinematic_tree(platform, rng):
    """R_z(psi) R_x(alpha) R_y(beta) e_z is the quadcopter's z axis in the URDF tree."""
    psi = platform.params.generator.yaw_offsets_rad
    for _ in range(10):
        i = int(rng.integers(4))
        a, b = rng.uniform(-np.pi, np.pi, 2)
        poses = platform.tree.link_poses({f"generator_{i}_tilt": a, f"generator_{i}_twist": b})
        np.testing.assert_allclose(
            poses[f"generator_{i}"].rotation, generator_rotation(psi[i], a, b), atol=1e-12
        )
        np.testing.assert_allclose(
            poses[f"generator_{i}"].translation, platform.params.generator_positions_m()[i]
        )


def test_generator_angles_invert_the_force(rng):
    """(T, alpha, beta) from a force give back that force."""
    for _ in range(50):
        psi = rng.uniform(-np.pi, np.pi)
        f = rng.normal(size=3) * 3
        T, a, b = generator_angles(psi, f)
        np.testing.assert_allclose(generator_force(psi, a, b, T), f, atol=1e-12)
        assert -np.pi / 2 <= b <= np.pi / 2


def test_manipulator_matrices(platform, rng):
    """M_M is SPD, G_M is the gradient of potential energy, and C_M matches the RNEA split."""
    md = ManipulatorDynamics(platform)
    m, data = md.model, md.model.createData()
    for _ in range(10):
        q = random_arm(platform, rng)
        v = rng.normal(size=4)
        M = md.mass_matrix(q)
        np.testing.assert_allclose(M, M.T)
        assert np.all(np.linalg.eigvalsh(M) > 0)

        # G = dV/dq with V = -sum m_i g . c_i, by central differences
        def potential(qq):
            md._set_gravity(None)
            pin.centerOfMass(m, data, qq)
            return -pin.computeTotalMass(m) * (m.gravity.linear @ data.com[0])

        h = 1e-6
        grad = np.array(
            [(potential(q + h * e) - potential(q - h * e)) / (2 * h) for e in np.eye(4)]
        )
        np.testing.assert_allclose(md.gravity(q), grad, atol=1e-7)
        # tau = M a + C + G (full inverse dynamics)
        a = rng.normal(size=4)
        md._set_gravity(None)
        tau = pin.rnea(m, data, q, v, a)
        np.testing.assert_allclose(M @ a + md.coriolis(q, v) + md.gravity(q), tau, atol=1e-10)
        np.testing.assert_allclose(md.forward(q, v, tau), a, atol=1e-8)
        # the one-pass form the arm controller uses, with the body tilted
        R = rpy_to_matrix(rng.uniform(-1.0, 1.0, 3))
        np.testing.assert_allclose(
            md.inverse_dynamics(q, v, a, R),
            md.mass_matrix(q) @ a + md.coriolis(q, v) + md.gravity(q, R),
            atol=1e-10,
        )


def test_external_jacobian_maps_tcp_force_to_torques(platform, rng):
    """J_ext F gives the torques that a TCP force does by virtual work (finite differences)."""
    md = ManipulatorDynamics(platform)
    m, data = md.model, md.model.createData()
    q = random_arm(platform, rng)
    F = np.array([0.3, -0.2, 0.5, 0, 0, 0])
    tau = md.external_jacobian(q) @ F
    h = 1e-6

    def tcp(qq):
        pin.framesForwardKinematics(m, data, qq)
        return data.oMf[md.tcp_frame_id].translation.copy()

    expected = np.array([F[:3] @ (tcp(q + h * e) - tcp(q - h * e)) / (2 * h) for e in np.eye(4)])
    np.testing.assert_allclose(tau, expected, atol=1e-7)


def test_gravity_follows_the_attitude(platform):
    """Upside down, the arm's gravity torques flip sign (Task 1 flies inverted)."""
    md = ManipulatorDynamics(platform)
    q = np.array([0.4, -0.3, 0.0, 0.01])
    np.testing.assert_allclose(
        md.gravity(q, rpy_to_matrix([np.pi, 0, 0])), -md.gravity(q), atol=1e-12
    )


def test_cross3_is_the_cross_product(rng):
    from uamkit.spatial import cross3

    for _ in range(20):
        a, b = rng.normal(size=3), rng.normal(size=3)
        np.testing.assert_allclose(cross3(a, b), np.cross(a, b), atol=1e-14)


def test_a_payload_adds_its_weight_to_the_arm_torques(platform, rng):
    """A point mass held in the palm link's frame adds J_p^T (m g) to G_M (J_p: the point's
    Jacobian), and dropping it restores the bare arm."""
    from uamkit.dynamics.manipulator import ManipulatorDynamics

    md = ManipulatorDynamics(platform)
    model, data = md.model, md.model.createData()
    m, p = 0.05, np.array([0.01, -0.02, 0.12])
    for _ in range(5):
        q = np.r_[rng.uniform(-1.2, 1.2, 3), 0.01, 0.01][: model.nq]
        R = rpy_to_matrix(rng.uniform(-1, 1, 3))
        bare = md.gravity(q, R)
        md.set_payload(pin.Inertia(m, p, np.zeros((3, 3))))
        held = md.gravity(q, R)
        md.set_payload(None)
        np.testing.assert_allclose(md.gravity(q, R), bare, atol=1e-12)
        # the point's translational Jacobian in F_B axes, and gravity in F_B
        J = pin.computeJointJacobian(model, data, q, md.payload_joint)  # local frame of the joint
        pin.forwardKinematics(model, data, q)
        R_j = data.oMi[md.payload_joint].rotation
        J_p = R_j @ (J[:3] - pin.skew(p) @ J[3:])
        g_B = -md.gravity_m_s2 * R[2]
        np.testing.assert_allclose(held - bare, -J_p.T @ (m * g_B), atol=1e-10)


def test_a_payload_joins_the_platforms_mass_properties(platform, rng):
    """A point mass held in the palm link's frame (where the gripper's weld holds a carried
    object) adds its mass, moves the CoM toward it and adds m (|r|^2 I - r r^T) to J about
    the body origin, r its position in F_B; dropping it restores the bare platform."""
    vd = VehicleDynamics(platform)
    model = platform.model
    data = model.createData()
    palm = model.getJointId(platform.arm_joint_names[2])  # the last revolute joint's link
    m, p = 0.05, np.array([0.01, -0.02, -0.12])
    for _ in range(5):
        q_M = random_arm(platform, rng)
        bare = vd.mass_properties(q_M)
        vd.set_payload(pin.Inertia(m, p, np.zeros((3, 3))))
        held = vd.mass_properties(q_M)
        vd.set_payload(None)
        again = vd.mass_properties(q_M)
        pin.forwardKinematics(model, data, platform.configuration(q_M))
        r = data.oMi[palm].act(p)  # the point in F_B (the fixed-base model's root is F_B)
        assert held.mass_kg == pytest.approx(bare.mass_kg + m, abs=1e-12)
        np.testing.assert_allclose(
            held.com_B_m, (bare.mass_kg * bare.com_B_m + m * r) / (bare.mass_kg + m), atol=1e-12
        )
        np.testing.assert_allclose(
            held.inertia_B_kgm2 - bare.inertia_B_kgm2,
            m * (float(r @ r) * np.eye(3) - np.outer(r, r)),
            atol=1e-12,
        )
        np.testing.assert_allclose(again.inertia_B_kgm2, bare.inertia_B_kgm2, atol=0)
