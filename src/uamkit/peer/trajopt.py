"""C++ TrajOpt (``tesseract-robotics==0.5.1``) on a VKC problem of ours, for side-by-side runs.

The chain goes over as the URDF + SRDF that :meth:`VirtualKinematicChain.to_urdf` and
:meth:`~VirtualKinematicChain.to_srdf` export; the problem's terms become TrajOpt term infos:

==========================  ==========================================================
ours                        TrajOpt
==========================  ==========================================================
eq. (4), W_v and W_a        ``JointVelTermInfo`` / ``JointAccTermInfo`` costs, coeffs W^2
                            (TrajOpt squares the differences and scales by the coeff)
eq. (5), chain closure      ``CartPoseTermInfo`` constraint at every waypoint: the
                            inverted object's original root frame at its world pose
eq. (6), goals              ``JointPosTermInfo`` (joint goals, within half our tolerance) or
                            ``CartPoseTermInfo`` (pose and position goals, exact) at the end
eq. (7), joint limits       the URDF limits (TrajOpt's variable bounds)
eq. (8), step limits        ``JointVelTermInfo`` / ``JointAccTermInfo`` constraints with
                            tolerances +- max step (and +- ratio x max step)
eqs. (9)-(10), collision    ``CollisionTermInfo`` constraint, margin = our safety distance +
                            planning buffer, over the SRDF's allowed pairs, checked
                            between waypoints as well (``collision_evaluator``)
fixed joints (gripper)      held at their start values (not in TrajOpt's group, or fixed)
==========================  ==========================================================

Timing covers ``ConstructProblem`` + ``OptimizeProblem``: the environment (parsing the URDF,
building the collision world) is made once beforehand, as our benchmark builds the problem once.
TrajOpt is handed our seed trajectory (IK goal state, interpolated) and so spends nothing on
finding a goal state, which our planner's time includes.
"""

from __future__ import annotations

import contextlib
import ctypes
import glob
import importlib.util
import os
import re
import sys
import tempfile
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
import pinocchio as pin

from uamkit.errors import PlanningError, UamkitError
from uamkit.planning.goals import JointGoal, PoseGoal, PositionGoal
from uamkit.planning.problem import TrajOptProblem

PACKAGE = "tesseract-robotics==0.5.1"
INSTALL_HINT = (
    f"the TrajOpt peer needs {PACKAGE} (newer releases do not import here): "
    'install it with `pip install -e ".[peer]"` in the repository (or `pip install '
    f'"{PACKAGE}"` into the same environment)'
)
GROUP = "vkc"  # the SRDF planning group: world -> chain tip
COLLISION_EVALUATORS = ("discrete_continuous", "cast_continuous", "single_timestep")


class PeerUnavailable(UamkitError):
    """The peer planner's package is not installed (or cannot express the problem)."""


def trajopt_available() -> bool:
    """True when ``tesseract_robotics`` can be imported."""
    return importlib.util.find_spec("tesseract_robotics") is not None


@dataclass
class _Modules:
    env: ModuleType
    common: ModuleType
    trajopt: ModuleType
    native: ModuleType
    libs: Path


_MODULES: _Modules | None = None


def _modules() -> _Modules:
    """Import tesseract lazily (it prints a banner and reads its log level at import)."""
    global _MODULES
    if _MODULES is None:
        if not trajopt_available():
            raise PeerUnavailable(INSTALL_HINT)
        # iterations are read from TrajOpt's own log (the binding does not return them)
        os.environ.setdefault("TRAJOPT_LOG_THRESH", "INFO")
        with _captured_output():
            from tesseract_robotics import tesseract_common, tesseract_environment
            from tesseract_robotics import tesseract_motion_planners_trajopt as trajopt
            from tesseract_robotics.tesseract_motion_planners_trajopt import (
                _tesseract_motion_planners_trajopt_python as native,
            )
        import tesseract_robotics

        libs = Path(tesseract_robotics.__file__).resolve().parent.parent / "tesseract_robotics.libs"
        _MODULES = _Modules(tesseract_environment, tesseract_common, trajopt, native, libs)
    return _MODULES


@contextlib.contextmanager
def _captured_output() -> Iterator[list[str]]:
    """Capture what C++ writes to the process's stdout and stderr (file descriptors 1, 2)."""
    box: list[str] = []
    sys.stdout.flush()
    sys.stderr.flush()
    libc = ctypes.CDLL(None)
    saved = [os.dup(1), os.dup(2)]
    with tempfile.TemporaryFile() as tmp:
        os.dup2(tmp.fileno(), 1)
        os.dup2(tmp.fileno(), 2)
        try:
            yield box
        finally:
            libc.fflush(None)
            os.dup2(saved[0], 1)
            os.dup2(saved[1], 2)
            for fd in saved:
                os.close(fd)
            tmp.seek(0)
            box.append(tmp.read().decode(errors="replace"))


def _contact_manager_config(libs: Path) -> str:
    """Tesseract's contact-manager plugin file, pointing at the Bullet factories in the wheel
    (whose library names carry a hash, so they are listed exactly)."""
    found = sorted(glob.glob(str(libs / "libtesseract_collision_bullet_factories*.so")))
    if not found:
        raise PeerUnavailable(
            f"the Bullet contact-manager plugin was not found in {libs}; " + INSTALL_HINT
        )
    library = Path(found[0]).name.removeprefix("lib").removesuffix(".so")
    return (
        "contact_manager_plugins:\n"
        f"  search_paths:\n    - {libs}\n"
        f"  search_libraries:\n    - {library}\n"
        "  discrete_plugins:\n    default: BulletDiscreteBVHManager\n    plugins:\n"
        "      BulletDiscreteBVHManager:\n        class: BulletDiscreteBVHManagerFactory\n"
        "  continuous_plugins:\n    default: BulletCastBVHManager\n    plugins:\n"
        "      BulletCastBVHManager:\n        class: BulletCastBVHManagerFactory\n"
    )


@dataclass
class PeerResult:
    """One TrajOpt solve, mapped back onto our chain's joints."""

    trajectory: np.ndarray  # (T, n) in our joint order
    solve_time_s: float
    iterations: int | None  # QP solves, from TrajOpt's log (None when its log is silenced)
    max_violation: float  # TrajOpt's own largest constraint violation at the end
    constraint_names: tuple[str, ...]
    constraint_violations: np.ndarray

    def worst_constraint(self) -> str:
        """Name of TrajOpt's most violated constraint (for messages)."""
        if not len(self.constraint_violations):
            return "-"
        return self.constraint_names[int(np.argmax(self.constraint_violations))]


class TrajOptPeer:
    """TrajOpt set up once for one problem (environment, joint mapping); :meth:`solve` runs it."""

    def __init__(
        self,
        problem: TrajOptProblem,
        *,
        collision_evaluator: str = "discrete_continuous",
        collision_coeff: float = 20.0,
        max_iterations: int = 500,
    ):
        if collision_evaluator not in COLLISION_EVALUATORS:
            raise PeerUnavailable(
                f"collision_evaluator must be one of {', '.join(COLLISION_EVALUATORS)}, "
                f"got {collision_evaluator!r}"
            )
        m = _modules()
        self.problem = problem
        self.collision_evaluator = collision_evaluator
        self.collision_coeff = collision_coeff
        self.max_iterations = max_iterations
        vkc = problem.vkc
        self.env = m.env.Environment()
        # the plugin file is read while the environment loads, and removed right after
        with tempfile.TemporaryDirectory(prefix="uamkit-trajopt-") as tmp:
            plugins = Path(tmp) / "contact_managers.yaml"
            plugins.write_text(_contact_manager_config(m.libs))
            srdf = vkc.to_srdf().replace(
                "</robot>", f'  <contact_managers_plugin_config filename="{plugins}" />\n</robot>'
            )
            with _captured_output() as log:
                ok = self.env.init(vkc.to_urdf(), srdf, m.common.GeneralResourceLocator())
        if not ok:
            raise PeerUnavailable(f"tesseract could not load the exported chain: {log[0][-500:]}")
        self.joint_names = tuple(self.env.getJointGroup(GROUP).getJointNames())
        self.index = np.array([vkc.index(j) for j in self.joint_names])
        fixed = set(problem.fixed_joints)
        missing = [j for j in vkc.joint_names if j not in self.joint_names and j not in fixed]
        if missing:
            raise PeerUnavailable(
                f"TrajOpt's group '{GROUP}' lacks the moving joints {missing} of '{problem.name}'"
            )
        # joints outside the group (the gripper) stay at their start values, and so do the
        # joints that mimic them (tesseract 0.5 does not follow URDF mimics)
        values = {j: float(problem.start[vkc.index(j)]) for j in vkc.joint_names}
        state = {j: v for j, v in values.items() if j not in self.joint_names}
        for joint in vkc.tree.joints:
            if joint.mimic is None:
                continue
            source, multiplier, offset = joint.mimic
            if source in self.joint_names and source not in fixed:
                raise PeerUnavailable(
                    f"joint '{joint.name}' mimics the moving joint '{source}', which TrajOpt's "
                    "tesseract 0.5 cannot follow"
                )
            state[joint.name] = multiplier * values.get(source, 0.0) + offset
        if state:
            self.env.setState(list(state), np.array(list(state.values())))
        self.fixed_dofs = np.array(
            [k for k, j in enumerate(self.joint_names) if j in fixed], dtype=np.int32
        )
        self._terms = self._static_terms()

    # --- the problem's terms ----------------------------------------------------------
    def _iso(self, X: pin.SE3) -> Any:
        iso = _modules().common.Isometry3d()
        iso.setMatrix(X.homogeneous)
        return iso

    def _joint_term(self, cls: str, name: str, coeffs: np.ndarray, tol: np.ndarray | None) -> Any:
        tt = _modules().trajopt
        n = len(self.joint_names)
        term = getattr(tt, cls)()
        term.name = name
        term.coeffs = np.asarray(coeffs, dtype=float)
        term.targets = np.zeros(n)
        term.first_step, term.last_step = 0, self.problem.T - 1
        if tol is None:
            term.term_type = tt.TermType_TT_COST
        else:
            term.lower_tols, term.upper_tols = -tol, tol
            term.term_type = tt.TermType_TT_CNT
        return term

    def _cart_term(self, name: str, frame: str, offset: pin.SE3, X_W: pin.SE3, t: int) -> Any:
        tt = _modules().trajopt
        term = tt.CartPoseTermInfo()
        term.name = name
        term.source_frame, term.source_frame_offset = frame, self._iso(offset)
        term.target_frame, term.target_frame_offset = "world", self._iso(X_W)
        term.timestep = t
        term.pos_coeffs = np.full(3, 10.0)
        term.rot_coeffs = np.full(3, 10.0)
        term.term_type = tt.TermType_TT_CNT
        return term

    def _link_frame(self, frame: str) -> tuple[str, pin.SE3]:
        """The URDF link carrying pinocchio frame ``frame``, and the frame's offset in it."""
        vkc = self.problem.vkc
        frames = vkc.model.frames
        links = set(self.env.getLinkNames())
        fid = vkc.frame_id(frame)
        while frames[fid].name not in links:
            if frames[fid].parentFrame == fid:
                raise PeerUnavailable(f"frame '{frame}' lies on no URDF link TrajOpt knows")
            fid = frames[fid].parentFrame
        data = vkc.model.createData()
        pin.framesForwardKinematics(vkc.model, data, self.problem.start)
        # the link's own (BODY) frame: a link name may also resolve to an object's true frame
        return frames[fid].name, data.oMf[fid].actInv(data.oMf[vkc.frame_id(frame)])

    def _static_terms(self) -> tuple[list[Any], list[Any]]:
        p, o = self.problem, self.problem.options
        n, T = len(self.joint_names), p.T
        step = p.max_step()[self.index]
        costs = [
            self._joint_term(
                "JointVelTermInfo", "velocity", np.full(n, o.weight_velocity**2), None
            ),
            self._joint_term(
                "JointAccTermInfo", "acceleration", np.full(n, o.weight_acceleration**2), None
            ),
        ]
        cnts = [
            self._joint_term("JointVelTermInfo", "step_limit", np.ones(n), step),
            self._joint_term(
                "JointAccTermInfo",
                "second_difference_limit",
                np.ones(n),
                step * o.max_second_difference_ratio,
            ),
        ]
        vkc = p.vkc
        for k, (fid, X_W) in enumerate(vkc.chain_constraints):
            link, offset = self._link_frame(vkc.model.frames[fid].name)
            cnts += [self._cart_term(f"chain{k}_{t}", link, offset, X_W, t) for t in range(1, T)]
        for g in p.goals:
            if isinstance(g, JointGoal):
                target = np.zeros(n)
                coeffs = np.zeros(n)
                tol = np.full(n, 0.5 * g.tolerance_value)
                for j, v in g.values.items():
                    k = self.joint_names.index(j)
                    target[k], coeffs[k] = v, 1.0
                term = self._joint_term("JointPosTermInfo", g.name, coeffs, tol)
                term.targets = target
                term.first_step = term.last_step = T - 1
                cnts.append(term)
            elif isinstance(g, (PoseGoal, PositionGoal)):
                link, offset = self._link_frame(g.frame)
                if isinstance(g, PoseGoal):
                    X_goal = g.X_W_goal
                else:
                    X_goal = pin.SE3(np.eye(3), np.asarray(g.p_W_goal, dtype=float))
                term = self._cart_term(g.name, link, offset, X_goal, T - 1)
                if isinstance(g, PositionGoal):
                    term.rot_coeffs = np.zeros(3)
                cnts.append(term)
            else:
                raise PeerUnavailable(
                    f"goal '{g.name}' ({type(g).__name__}) has no TrajOpt counterpart here"
                )
        cnts.append(self._collision_term())
        return costs, cnts

    def _collision_term(self) -> Any:
        tt = _modules().trajopt
        p, o = self.problem, self.problem.options
        term = tt.CollisionTermInfo()
        term.name = "collision"
        term.term_type = tt.TermType_TT_CNT
        term.evaluator_type = {
            "single_timestep": tt.CollisionEvaluatorType_SINGLE_TIMESTEP,
            "discrete_continuous": tt.CollisionEvaluatorType_DISCRETE_CONTINUOUS,
            "cast_continuous": tt.CollisionEvaluatorType_CAST_CONTINUOUS,
        }[self.collision_evaluator]
        term.first_step, term.last_step = 0, p.T - 1
        term.longest_valid_segment_length = 0.05
        margin = o.safety_distance_m + o.planning_buffer_m
        term.info = tt.createSafetyMarginDataVector(p.T, margin, self.collision_coeff)
        for pair, distance in p.pair_safety.items():
            a, b = sorted(pair)
            for info in term.info:
                info.setPairSafetyMarginData(
                    a, b, distance + o.planning_buffer_m, self.collision_coeff
                )
        return term

    # --- solving ----------------------------------------------------------------------
    def solve(self, seed: np.ndarray) -> PeerResult:
        """Optimize from ``seed`` ((T, n) in our joint order)."""
        m = _modules()
        tt, p = m.trajopt, self.problem
        seed = np.asarray(seed, dtype=float)
        if seed.shape != (p.T, p.n):
            raise PlanningError(f"seed has shape {seed.shape}, expected {(p.T, p.n)}")
        pci = tt.ProblemConstructionInfo(self.env)
        pci.kin = self.env.getJointGroup(GROUP)
        info = pci.basic_info
        info.n_steps, info.manip, info.use_time = p.T, GROUP, False
        info.convex_solver = tt.ModelType(tt.ModelType.OSQP)
        info.fixed_timesteps = np.array([0], dtype=np.int32)
        if len(self.fixed_dofs):
            info.fixed_dofs = self.fixed_dofs
        pci.init_info.type = tt.InitInfo.GIVEN_TRAJ
        pci.init_info.data = np.ascontiguousarray(seed[:, self.index])
        pci.opt_info.max_iter = self.max_iterations
        costs, cnts = self._terms
        for term in costs:
            pci.cost_infos.append(term)
        for term in cnts:
            pci.cnt_infos.append(term)
        with _captured_output() as log:
            t0 = time.perf_counter()
            prob = tt.ConstructProblem(pci)
            res = m.native.OptimizeProblem(prob)
            elapsed = time.perf_counter() - t0
        X = seed.copy()
        X[:, self.index] = np.asarray(res.traj, dtype=float)
        viols = np.asarray(res.cnt_viols, dtype=float)
        return PeerResult(
            trajectory=X,
            solve_time_s=elapsed,
            iterations=_qp_solves(log[0]),
            max_violation=float(viols.max()) if viols.size else 0.0,
            constraint_names=tuple(res.cnt_names),
            constraint_violations=viols,
        )


def _qp_solves(log: str) -> int | None:
    """The QP solves TrajOpt reports at the end of its run (INFO level), if it logged them."""
    found = re.findall(r"n qp solves:\s*(\d+)", log)
    return sum(int(k) for k in found) if found else None
