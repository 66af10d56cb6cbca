"""Plan a whole scenario step by step; the scene state carries over between steps."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import pinocchio as pin

from uamkit.errors import ScenarioError, UamkitError
from uamkit.models.params import load_params
from uamkit.models.platform import PlatformModel, build_platform, default_platform
from uamkit.planning.collision import CollisionModel
from uamkit.planning.problem import PlannerOptions
from uamkit.tasks.actions import ACTIONS, ActionContext, Segment
from uamkit.tasks.scenario import Scenario
from uamkit.tasks.scene import Scene, initial_scene
from uamkit.vkc.chain import VIRTUAL_BASE_JOINTS, build_vkc

Progress = Callable[[str], None]


@dataclass(frozen=True, eq=False)
class StepResult:
    """One planned (or failed) step."""

    index: int
    name: str
    action: str
    success: bool
    segments: tuple[Segment, ...] = ()
    planning_time_s: float = 0.0
    events: tuple[str, ...] = ()
    error: str | None = None

    @property
    def iterations(self) -> int:
        """Solver iterations over the step's segments."""
        return sum(s.result.iterations for s in self.segments)

    @property
    def min_clearance_m(self) -> float:
        """Smallest verified clearance over the step's segments."""
        return min((s.result.min_clearance_m for s in self.segments), default=float("inf"))

    @property
    def max_violation(self) -> float:
        """Largest remaining constraint violation over the step's segments."""
        return max((s.result.max_violation for s in self.segments), default=0.0)

    def summary(self) -> dict[str, object]:
        """The step's entry of ``summary.json``."""
        out: dict[str, object] = {
            "name": self.name,
            "action": self.action,
            "success": self.success,
            "planning_time_s": self.planning_time_s,
            "iterations": self.iterations,
            "min_clearance_m": self.min_clearance_m if self.segments else None,
            "max_constraint_violation": self.max_violation,
            "segments": len(self.segments),
        }
        if self.error:
            out["error"] = self.error
        return out


@dataclass(frozen=True, eq=False)
class TaskPlan:
    """A whole scenario's plan: the steps and the scenes between them."""

    scenario: Scenario
    platform: PlatformModel
    steps: tuple[StepResult, ...]
    scenes: tuple[Scene, ...]  # before the first step, then after each planned step
    planning_time_s: float
    success: bool = field(default=False)

    @property
    def failed_step(self) -> StepResult | None:
        """The step that stopped the task, if any."""
        return next((s for s in self.steps if not s.success), None)


def robot_platform(scenario: Scenario) -> PlatformModel:
    """The scenario's platform: its parameter file, or the paper's UAM."""
    return (
        build_platform(load_params(scenario.robot_params))
        if scenario.robot_params
        else default_platform()
    )


def check_scenario(scenario: Scenario, platform: PlatformModel) -> Scene:
    """Everything that can be checked before planning: the start state (names, limits, no
    collision) and the sequence (what is held when). Returns the initial scene."""
    src = str(scenario.path) if scenario.path else scenario.name
    robot_joints = (*VIRTUAL_BASE_JOINTS, *platform.arm_joint_names)
    for key in scenario.start:
        if key not in robot_joints:
            raise ScenarioError(
                f"{src}: robot.start.{key}: unknown joint; robot joints are: {', '.join(robot_joints)}"
            )
    scene = initial_scene(scenario, platform)
    vkc = build_vkc(platform, objects=scene.static_objects(), obstacles=scene.obstacles)
    q = vkc.state(dict(zip(scene.joint_names, scene.q, strict=True)))
    for k, name in enumerate(vkc.joint_names):
        if not vkc.lower[k] - 1e-9 <= q[k] <= vkc.upper[k] + 1e-9:
            raise ScenarioError(
                f"{src}: robot.start.{name}: {q[k]:.4g} is outside [{vkc.lower[k]:.4g}, {vkc.upper[k]:.4g}]"
            )
    col = CollisionModel(vkc, 0.0)
    data = vkc.model.createData()
    pin.forwardKinematics(vkc.model, data, q)
    col.update(data)
    hits = [col.pair_links[pd.pair] for pd in col.near(0.0) if pd.distance < 0.0]
    if hits:
        raise ScenarioError(
            f"{src}: robot.start: the robot starts in collision ({hits[0][0]} / {hits[0][1]})"
        )
    holding: str | None = None
    articulated = False
    for step in scenario.steps:
        where = f"{src}: steps[{step.index}] ('{step.name}')"
        if step.action == "grasp":
            obj = scenario.object(step.object or "")
            if not obj.movable and not any(
                j.is_moving for j in obj.tree.path_from_root(step.link or "")
            ):
                raise ScenarioError(
                    f"{where}: '{obj.name}/{step.link}' is fixed to the world and "
                    f"'{obj.name}' is not movable (set movable = true to carry it)"
                )
            holding, articulated = obj.name, not obj.movable
        elif step.action == "release":
            if holding is None:
                raise ScenarioError(f"{where}: release, but the gripper holds nothing")
            holding = None
        elif step.action == "articulate":
            if holding != step.object or not articulated:
                raise ScenarioError(
                    f"{where}: articulate '{step.object}' needs a grasp of its handle first "
                    f"(the gripper holds {holding or 'nothing'})"
                )
        elif step.action in ("place", "insert"):
            if holding != step.object or articulated:
                raise ScenarioError(
                    f"{where}: {step.action} '{step.object}' needs it picked up first "
                    f"(the gripper holds {holding or 'nothing'})"
                )
            holding = None
        elif step.action == "goto" and holding is not None and articulated:
            raise ScenarioError(
                f"{where}: goto while holding the articulated '{holding}'; release it first"
            )
        elif step.action == "goto" and step.frame == "held" and (holding is None or articulated):
            raise ScenarioError(f"{where}: goto with 'held' needs a carried object")
    return scene


def plan_task(scenario: Scenario, progress: Progress | None = None) -> TaskPlan:
    """Plan every step in order; a failed step stops the task (and is reported, not raised)."""
    say = progress or (lambda _m: None)
    platform = robot_platform(scenario)
    scene = check_scenario(scenario, platform)
    scenes = [scene]
    results: list[StepResult] = []
    t_all = time.perf_counter()
    n = len(scenario.steps)
    for step in scenario.steps:
        say(f"planning step {step.index + 1}/{n}: {step.name} ({step.action})")
        spec = step.planner or scenario.planner
        options = PlannerOptions(
            n_waypoints=spec.waypoints,
            safety_distance_m=spec.safety_distance_m,
            restarts=spec.restarts,
            max_generator_twist_rad=spec.max_generator_twist_rad or None,
            max_tilt_rad=spec.max_tilt_rad or None,
            max_generator_tilting_rad=spec.max_generator_tilting_rad or None,
            seed=scenario.seed + step.index,
        )
        ctx = ActionContext(platform, options)
        t0 = time.perf_counter()
        try:
            outcome = ACTIONS[step.action](ctx, scene, step)
        except UamkitError as exc:  # a planning failure, or a step that cannot apply here
            results.append(
                StepResult(
                    step.index,
                    step.name,
                    step.action,
                    False,
                    planning_time_s=time.perf_counter() - t0,
                    error=str(exc),
                )
            )
            say(f"  step {step.index + 1} failed: {exc}")
            break
        scene = outcome.scene
        scenes.append(scene)
        dt = time.perf_counter() - t0
        results.append(
            StepResult(
                step.index, step.name, step.action, True, outcome.segments, dt, outcome.events
            )
        )
        say(f"  done in {dt:.2f} s, min clearance {results[-1].min_clearance_m * 1000:.1f} mm")
    ok = len(results) == n and all(r.success for r in results)
    return TaskPlan(
        scenario, platform, tuple(results), tuple(scenes), time.perf_counter() - t_all, ok
    )


__all__ = ["StepResult", "TaskPlan", "check_scenario", "plan_task"]
