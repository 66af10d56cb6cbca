"""How close the flown platform came to the scene.

The robot's collision shapes make no contacts in the simulated world (:mod:`uamkit.sim.world`:
the planner keeps them clear), so a flight whose tracking error took a quadcopter into the
door would otherwise count as flown. Here every log row of the flight (the remote-PC rate)
puts the world where it was and measures, with MuJoCo's signed distances
(``mj_geomDistance``), the planner's collision shapes of the platform (the frame's box, the
authors' sphere around each quadcopter, the arm's boxes) against every shape of the scene
(objects, obstacles, the floor). As in planning, the gripper's links (``GRIPPER_GROUP``) are
not checked against what the plan closes the gripper on (the handle's body, a carried object),
and a carried object's own contacts are the physics' business, not the platform's.

Between log rows the platform moves a few millimetres (10 ms at 0.3 m/s: 3 mm), so this is a
measurement at the log's samples, not a certificate like the planner's verifier.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import mujoco
import numpy as np

from uamkit.models.mjcf import COLLISION_GROUP
from uamkit.models.platform import BASE_LINK
from uamkit.sim.world import SimWorld
from uamkit.vkc.chain import GRIPPER_GROUP

REPORT_WITHIN_M = 0.1  # distances are measured exactly up to this; farther pairs count as this


@dataclass(frozen=True)
class Clearance:
    """The flight's closest approach between the platform and the scene."""

    # the smallest signed distance (m; negative: the shapes overlap); REPORT_WITHIN_M (and no
    # names) when nothing came that near
    min_m: float
    robot: str  # the platform's shape (geom name) and the scene's, at the closest approach
    scene: str
    t_s: float | None  # when (s; None when nothing came that near)
    samples: int  # log rows measured

    def as_dict(self) -> dict[str, object]:
        """JSON-ready."""
        return asdict(self)


def checked_pairs(world: SimWorld) -> tuple[np.ndarray, np.ndarray]:
    """(robot geom ids, scene geom ids) of every pair the flight is checked on, as two arrays."""
    m = world.model
    base = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, BASE_LINK)
    gripper = {mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, b) for b in GRIPPER_GROUP}
    held = {int(m.eq_obj2id[e]) for e in world.welds.values()}  # what the gripper closes on
    robot, scene = [], []
    for g in range(m.ngeom):
        body = int(m.geom_bodyid[g])
        if m.body_rootid[body] == base:
            if m.geom_group[g] == COLLISION_GROUP:
                robot.append(g)
        elif (
            m.geom_group[g] in (0, COLLISION_GROUP)
            and m.geom_type[g] != mujoco.mjtGeom.mjGEOM_PLANE
        ):
            scene.append(g)
    pairs = [
        (a, b)
        for a in robot
        for b in scene
        if not (int(m.geom_bodyid[a]) in gripper and int(m.geom_bodyid[b]) in held)
    ]
    arr = np.array(pairs, dtype=int).reshape(-1, 2)
    return arr[:, 0], arr[:, 1]


def flight_clearance(world: SimWorld, t: np.ndarray, qpos: np.ndarray) -> Clearance:
    """The closest approach over the flight's log rows (``t`` (K,), ``qpos`` (K, nq))."""
    m = world.model
    d = mujoco.MjData(m)  # the run's own data stays as the flight left it
    ra, sb = checked_pairs(world)
    if not len(ra) or not len(t):
        return Clearance(REPORT_WITHIN_M, "", "", None, len(t))
    rbound = m.geom_rbound
    reach = rbound[ra] + rbound[sb] + REPORT_WITHIN_M
    fromto = np.zeros(6)
    best = REPORT_WITHIN_M
    at: tuple[int, int, float | None] = (-1, -1, None)
    for k in range(len(t)):
        d.qpos[:] = qpos[k]
        mujoco.mj_kinematics(m, d)
        gap = np.linalg.norm(d.geom_xpos[ra] - d.geom_xpos[sb], axis=1)
        for i in np.flatnonzero(gap < reach):
            dist = mujoco.mj_geomDistance(m, d, int(ra[i]), int(sb[i]), REPORT_WITHIN_M, fromto)
            if dist < best:
                best, at = dist, (int(ra[i]), int(sb[i]), float(t[k]))

    def name(g: int) -> str:
        return (m.geom(g).name or f"geom {g}") if g >= 0 else ""

    return Clearance(float(best), name(at[0]), name(at[1]), at[2], len(t))
