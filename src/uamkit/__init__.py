"""uamkit: sequential manipulation planning, control and simulation for over-actuated UAMs.

The public API (everything a script needs; see ``examples/``)::

    import uamkit
    scenario = uamkit.load_scenario("drawer")            # a shipped name or a TOML file
    task_plan = uamkit.plan_task(scenario)                 # plan and verify every step
    uamkit.write_plan_results(task_plan, "results/drawer") # plan.json + summary.json
    flight = uamkit.simulate_plan(task_plan, scenario)     # fly it in the closed loop

Lower down: ``uamkit.build_vkc`` and ``uamkit.plan_problem`` plan one action on a virtual
kinematic chain; ``uamkit.Plan`` is the typed contract between planning and flight.

The layers, bottom to top (checked by import-linter, see ``pyproject.toml``): core helpers and
``models``; ``dynamics`` and ``vkc``; ``planning`` and ``control``; ``plan`` (the contract);
``tasks`` and ``sim`` (which meet only in ``plan``); ``scenario`` and ``viz``; ``pipeline``
and ``peer``; ``campaign`` and ``rig``; ``bench``; ``cli``. Names here are imported on first use, so ``import uamkit`` stays light.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from uamkit.errors import (
    ModelError,
    ParameterError,
    PlanningError,
    ScenarioError,
    UamkitError,
    renamed,
)

__version__ = "0.1.0"

# public name -> the module that defines it
_API = {
    "load_scenario": "uamkit.scenario",
    "parse_scenario": "uamkit.scenario",
    "Scenario": "uamkit.scenario",
    "shipped_scenarios": "uamkit.scenario",
    "plan_task": "uamkit.pipeline",
    "simulate_plan": "uamkit.pipeline",
    "write_plan_results": "uamkit.pipeline",
    "write_flight_results": "uamkit.pipeline",
    "SimulatedFlight": "uamkit.pipeline",
    "TaskPlan": "uamkit.tasks.runner",
    "TaskSpec": "uamkit.tasks.steps",
    "Plan": "uamkit.plan",
    "PlanStep": "uamkit.plan",
    "Segment": "uamkit.plan",
    "GripperEvent": "uamkit.plan",
    "read_plan": "uamkit.plan",
    "SimConfig": "uamkit.sim.config",
    "SimResult": "uamkit.sim.loop",
    "PlannerOptions": "uamkit.planning.problem",
    "TrajOptProblem": "uamkit.planning.problem",
    "PlanResult": "uamkit.planning.result",
    "plan_problem": "uamkit.planning.solver",
    "build_vkc": "uamkit.vkc.chain",
    "VirtualKinematicChain": "uamkit.vkc.chain",
    "SceneObject": "uamkit.models.scene",
    "Obstacle": "uamkit.models.scene",
    "SceneSpec": "uamkit.models.scene",
    "PlatformModel": "uamkit.models.platform",
    "default_platform": "uamkit.models.platform",
}
_RENAMED = {"plan_problem": "plan"}  # public name -> the defining module's name
# names of 0.1, kept for one release: old name -> the new one (it warns when used)
_DEPRECATED = {"Flight": "SimulatedFlight", "WorldSpec": "SceneSpec"}

if TYPE_CHECKING:
    from uamkit.models.platform import PlatformModel, default_platform
    from uamkit.models.scene import Obstacle, SceneObject, SceneSpec
    from uamkit.pipeline import (
        SimulatedFlight,
        plan_task,
        simulate_plan,
        write_flight_results,
        write_plan_results,
    )
    from uamkit.plan import GripperEvent, Plan, PlanStep, Segment, read_plan
    from uamkit.planning.problem import PlannerOptions, TrajOptProblem
    from uamkit.planning.result import PlanResult
    from uamkit.planning.solver import plan as plan_problem
    from uamkit.scenario import Scenario, load_scenario, parse_scenario, shipped_scenarios
    from uamkit.sim.config import SimConfig
    from uamkit.sim.loop import SimResult
    from uamkit.tasks.runner import TaskPlan
    from uamkit.tasks.steps import TaskSpec
    from uamkit.vkc.chain import VirtualKinematicChain, build_vkc


def __getattr__(name: str) -> Any:
    if name in _DEPRECATED:
        new = _DEPRECATED[name]
        return renamed(f"uamkit.{name}", f"uamkit.{new}", __getattr__(new))
    module = _API.get(name)
    if module is None:
        raise AttributeError(f"module 'uamkit' has no attribute '{name}'")
    value = getattr(importlib.import_module(module), _RENAMED.get(name, name))
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(__all__)


__all__ = [
    "GripperEvent",
    "ModelError",
    "Obstacle",
    "ParameterError",
    "Plan",
    "PlanResult",
    "PlanStep",
    "PlannerOptions",
    "PlanningError",
    "PlatformModel",
    "Scenario",
    "ScenarioError",
    "SceneObject",
    "SceneSpec",
    "Segment",
    "SimConfig",
    "SimResult",
    "SimulatedFlight",
    "TaskPlan",
    "TaskSpec",
    "TrajOptProblem",
    "UamkitError",
    "VirtualKinematicChain",
    "__version__",
    "build_vkc",
    "default_platform",
    "load_scenario",
    "parse_scenario",
    "plan_problem",
    "plan_task",
    "read_plan",
    "shipped_scenarios",
    "simulate_plan",
    "write_flight_results",
    "write_plan_results",
]
