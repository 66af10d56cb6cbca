"""A readable / JSON-ready summary of a platform model (``uamkit model``)."""

from __future__ import annotations

from typing import Any

import numpy as np

from uamkit.dynamics.vehicle import VehicleDynamics
from uamkit.errors import ParameterError
from uamkit.models.platform import PlatformModel


def check_arm_configuration(platform: PlatformModel, q_M: np.ndarray) -> np.ndarray:
    """``q_M`` as an array, refused if it has the wrong size or leaves the joint limits."""
    names = platform.arm_joint_names
    q = np.asarray(q_M, dtype=float).ravel()
    if q.shape != (len(names),):
        raise ParameterError(
            "arm", [float(v) for v in q], f"{len(names)} values for {', '.join(names)}"
        )
    m = platform.model
    for k, name in enumerate(names):
        jid = m.getJointId(name)
        lo, hi = m.lowerPositionLimit[m.idx_qs[jid]], m.upperPositionLimit[m.idx_qs[jid]]
        if not lo - 1e-9 <= q[k] <= hi + 1e-9:
            raise ParameterError(
                f"arm[{k}] ({name})", float(q[k]), f"a value in [{lo:.4g}, {hi:.4g}]"
            )
    return q


def model_summary(platform: PlatformModel, q_M: np.ndarray | None = None) -> dict[str, Any]:
    """Mass, CoM, inertia, thrust figures and joints of ``platform`` at arm pose ``q_M``."""
    p = platform.params
    q = check_arm_configuration(platform, platform.neutral_arm() if q_M is None else q_M)
    props = VehicleDynamics(platform).mass_properties(q)
    weight = p.total_mass_kg * p.gravity_m_s2
    m = platform.model
    joints = []
    for jid in range(1, m.njoints):
        name = m.names[jid]
        j = platform.tree.joint(name)
        joints.append(
            {
                "name": name,
                "type": j.type,
                "lower": j.lower,
                "upper": j.upper,
                "velocity_limit": j.velocity,
                "effort_limit": j.effort,
                "mimic": None if j.mimic is None else j.mimic[0],
            }
        )
    gimbals = [j for j in platform.tree.joints if j.name.endswith(("_tilt", "_twist"))]
    return {
        "name": p.name,
        "total_mass_kg": round(p.total_mass_kg, 6),
        "arm_configuration": dict(zip(platform.arm_joint_names, q.tolist(), strict=True)),
        "com_B_m": props.com_B_m.tolist(),
        "inertia_B_kgm2": props.inertia_B_kgm2.tolist(),
        "generator_count": p.n_generators,
        "motor_count": p.n_generators * p.generator.rotor_count,
        "gimbal_joint_count": len(gimbals),
        "max_thrust_per_motor_n": p.generator.rotor_thrust_max_n,
        "max_thrust_per_generator_n": p.generator.max_thrust_n,
        "max_total_thrust_n": round(p.max_total_thrust_n, 6),
        "hover_thrust_per_generator_n": weight / p.n_generators,
        "thrust_to_weight": p.max_total_thrust_n / weight,
        "arm_joints": list(platform.arm_joint_names),
        "joints": joints,
        "provenance": dict(p.provenance),
    }


def format_summary(s: dict[str, Any]) -> str:
    """Human-readable text of :func:`model_summary`."""
    c = s["com_B_m"]
    J = np.asarray(s["inertia_B_kgm2"]) * 1e4
    lines = [
        f"UAM platform '{s['name']}'",
        f"  total mass            {s['total_mass_kg']:.3f} kg",
        "  arm configuration     "
        + ", ".join(f"{k}={v:.3f}" for k, v in s["arm_configuration"].items()),
        f"  CoM in body frame     [{c[0]:+.4f}, {c[1]:+.4f}, {c[2]:+.4f}] m",
        "  inertia about F_B     diag [" + ", ".join(f"{v:.2f}" for v in np.diag(J)) + "] kg cm^2",
        f"  thrust generators     {s['generator_count']} ({s['motor_count']} motors, "
        f"{s['gimbal_joint_count']} passive gimbal joints)",
        f"  max thrust            {s['max_thrust_per_motor_n']:.2f} N per motor, "
        f"{s['max_thrust_per_generator_n']:.2f} N per generator, {s['max_total_thrust_n']:.2f} N total",
        f"  hover thrust          {s['hover_thrust_per_generator_n']:.3f} N per generator",
        f"  thrust-to-weight      {s['thrust_to_weight']:.2f}",
        "  joints (limits):",
    ]
    for j in s["joints"]:
        extra = f"  mimics {j['mimic']}" if j["mimic"] else ""
        span = (
            "(unlimited)"
            if j["type"] == "continuous"
            else f"[{j['lower']:+.4g}, {j['upper']:+.4g}]"
        )
        lines.append(f"    {j['name']:<20} {j['type']:<10} {span}{extra}")
    return "\n".join(lines)
