"""Wider margins where a motion's ends allow them: a problem whose pairs are kept farther apart
than it asks, except where its start or end is nearer (there, no nearer than the ends are),
and a planned motion re-optimized with it.

The platform tracks its plan only to the error the world pushes it by. The replanner widens
the rest of a segment in flight by the tracking error it measures (:mod:`uamkit.sim.replanning`);
:func:`widen_plan` does the same before take-off by the error the world is expected to push
by (``PlannerOptions.world_margin_m``): a motion whose ends are near something (an approach to
a handle, a carry into a shelf) keeps those ends as planned, and the rest of it the margin
wherever there is room for it.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin

from uamkit.errors import PlanningError
from uamkit.models.scene import SEP
from uamkit.planning.collision import CollisionModel
from uamkit.planning.problem import TrajOptProblem
from uamkit.planning.result import PlanResult, Round
from uamkit.planning.solver import replan, verify_problem


def widened(
    problem: TrajOptProblem, margin: float, start: np.ndarray, end: np.ndarray, waypoints: int
) -> TrajOptProblem:
    """``problem`` from ``start`` to its goal at ``end`` in ``waypoints``, every pair kept
    ``margin`` apart (where wider than the problem's own distances) except where the start or
    the end is nearer: there, no nearer than the start and the end are (and never nearer than
    the problem's own distance), so that both ends stay valid; in an articulation, the pairs
    the robot's links are not in keep theirs (:func:`chain_driven_pairs`)."""
    base = problem.options.safety_distance_m
    options = dataclasses.replace(problem.options, n_waypoints=waypoints)
    if margin <= base:
        return dataclasses.replace(problem, start=start, options=options)
    model = CollisionModel(problem.vkc, margin, problem.pair_safety)
    data = problem.vkc.model.createData()
    caps: dict[frozenset[str], float] = {}
    for x in (start, end):
        pin.framesForwardKinematics(problem.vkc.model, data, np.asarray(x, dtype=float))
        model.update(data)
        for near in model.near(0.0):
            links = frozenset(model.pair_links[near.pair])
            floor = problem.pair_safety.get(links, base)
            caps[links] = max(floor, min(caps.get(links, margin), near.distance))
    options = dataclasses.replace(options, safety_distance_m=margin)
    pairs = {**problem.pair_safety, **caps, **chain_driven_pairs(problem, model)}
    return dataclasses.replace(problem, start=start, options=options, pair_safety=pairs)


def chain_driven_pairs(
    problem: TrajOptProblem, model: CollisionModel
) -> dict[frozenset[str], float]:
    """In an articulation, the pairs with no link of the robot's (the moved object and what it
    carries against the world) keep the distance they were planned with: the object's path is
    its joint's, which a re-optimization of the robot's motion keeps, so none can widen them
    (asked to, it breaks the chain); the tracking error moves the robot's links."""
    if problem.vkc.grasp is None:
        return {}
    tree = problem.vkc.tree
    # the robot's links: under the chain's first joint (the virtual base's), none an object's
    below = tree.subtree_links(tree.joint(problem.vkc.joint_names[0]).child)
    robot = {name for name in below if SEP not in name}
    base = problem.options.safety_distance_m
    return {
        frozenset(links): problem.pair_safety.get(frozenset(links), base)
        for links in model.pair_links
        if links[0] not in robot and links[1] not in robot
    }


def reoptimized_wider(
    problem: TrajOptProblem,
    margin: float,
    start: np.ndarray,
    end: np.ndarray,
    warm: np.ndarray,
) -> tuple[TrajOptProblem, PlanResult, np.ndarray]:
    """``problem`` from ``start`` re-optimized (:func:`~uamkit.planning.solver.replan`) from the
    warm start ``warm`` (waypoints x joints) with the ``margin`` of :func:`widened`, its end
    then held to ``end`` (what comes next starts there) and the whole verified again: the
    wider problem, the optimizer's result and the verified waypoints. Raises
    :class:`PlanningError` (its ``result`` the optimizer's, where there is one) where the
    re-optimization or the motion with its end held does not verify."""
    wide = widened(problem, margin, start, end, len(warm))
    result = replan(wide, warm)
    X = np.array(result.trajectory, dtype=float)
    X += np.linspace(0.0, 1.0, len(X))[:, None] * (np.asarray(end, dtype=float) - X[-1])
    report = verify_problem(wide, X)
    if not report.ok:
        raise PlanningError(
            "its end held to the plan's: " + report.summary()[:180], problem=wide, result=result
        )
    return wide, dataclasses.replace(result, verification=report), X


def widen_plan(
    problem: TrajOptProblem, result: PlanResult, margin_m: float
) -> tuple[TrajOptProblem, PlanResult] | None:
    """``result`` (a verified plan of ``problem``) re-optimized with every pair kept
    ``margin_m`` farther than the problem's safety distance where its start and end allow,
    warm-started from it, its end held to the plan's (:func:`reoptimized_wider`); the wider
    problem and its verified plan, or None where the wider motion does not verify (the plan as
    made stands)."""
    X = np.asarray(result.trajectory, dtype=float)
    margin = problem.options.safety_distance_m + margin_m
    try:
        wide, again, Y = reoptimized_wider(problem, margin, X[0], X[-1], X)
    except PlanningError:
        return None
    widened_result = dataclasses.replace(
        again,
        trajectory=Y,
        min_clearance_m=again.verification.min_clearance_m,
        solve_time_s=result.solve_time_s + again.solve_time_s,
        iterations=result.iterations + again.iterations,
        attempts=result.attempts + 1,
        round=Round.WIDENED,
    )
    return wide, widened_result
