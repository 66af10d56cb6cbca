"""Replanning in flight: the rest of the segment being flown re-optimized, with the clearance
the world is taking from it, and spliced into the reference without a jump.

On a fixed period (``SimConfig.replan_hz``), and at once where the tracking error exceeds
``replan_error_m``, the :class:`Replanner` re-optimizes the rest of the segment being flown
from where the reference will be at the splice time ``t + replan_latency_s`` (when the new
reference can be flown: the replan's latency), with the segment's own planning problem,
warm-started from the trajectory being flown (:func:`uamkit.planning.solver.replan`,
:func:`~uamkit.planning.solver.warm_seed`), and a clearance margin that grows with the
largest tracking error of the last second (``replan_margin_gain`` times it, over the plan's
safety distance; :func:`widened`): the rest of the motion keeps away from the obstacles by
what the air is pushing the platform by. Where the segment's start or end is nearer an
obstacle than that (a grasp's approach ends at its handle), that pair keeps the distance the
ends have. The new trajectory's end is held to the old one's (the next segment starts
there), and the whole is verified by the independent verifier; one that does not verify, or
(on a clock of its own) comes later than the latency, is not used, and the reference flies
on as it was.

The new path keeps the segment's timing (its path parameter follows the same minimum-jerk
law over the same duration, so that the segments after it, the gripper's events and the holds
stay when they were), and it takes over from the flown reference over ``replan_blend_s`` with
a quintic blend, so that the reference stays continuous in position, velocity and
acceleration. The reference's samples from the splice time to the segment's end are
rewritten in place (as the grasp compensation shifts them, whose shift they keep), so that
the loop flies them and logs them as it does any reference.

The replan starts where the reference will be, not where the platform is measured: a
reference re-anchored on the measured state every replan, behind the latency, feeds the
tracking error back into the reference. Measured on the drawer in the ``moderate`` preset
(replans at 5 Hz, 0.1 s latency), re-anchoring the whole state made the attitude error grow
by a factor of 1.3 to 1.6 each replan until the platform struck the table; re-anchoring the
position alone cut the flown clearance of one seed from 8.0 to 4.8 mm and struck the table on
the other.

Which segments replan: those whose chain is the robot alone (free flight, a carry with the
object rigidly held). A segment that moves an articulated object (its chain closed through
the object's joints) keeps its plan.
"""

from __future__ import annotations

import collections
import dataclasses
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pinocchio as pin
from scipy.interpolate import CubicSpline

from uamkit.errors import PlanningError
from uamkit.planning.collision import CollisionModel
from uamkit.planning.problem import TrajOptProblem
from uamkit.planning.solver import replan, verify_problem, warm_seed
from uamkit.sim.config import SimConfig
from uamkit.sim.reference import FlightSamples, Reference, flight_samples
from uamkit.trajectory import SPEED, TimedPath, joint_kind, minimum_jerk

MIN_REMAINING_S = 0.5  # a segment with less of its motion left than this is not replanned
MIN_WAYPOINTS = 5  # the fewest waypoints of a replanned rest
ERROR_WINDOW_S = 1.0  # the margin grows with the largest tracking error over the last this


Path = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray]]


@dataclass
class ReplanStats:
    """What the replanner did (``summary.json``'s ``replanning``)."""

    requested: int = 0  # replans begun (a segment's rest long enough, its chain the robot's)
    used: int = 0  # verified and spliced in
    rejected: int = 0  # did not verify (the reference flown on as it was)
    late: int = 0  # took longer than the latency allowed (dropped)
    triggered: int = 0  # of those begun, begun at once by the tracking error
    compute_s: list[float] = field(default_factory=list)  # each replan's wall time
    iterations: list[int] = field(default_factory=list)
    reasons: list[str] = field(default_factory=list)  # why each rejected one was
    margins: list[float] = field(default_factory=list)  # each replan's clearance margin (m)

    def as_dict(self) -> dict[str, Any]:
        c = np.asarray(self.compute_s) if self.compute_s else np.zeros(1)
        return {
            "requested": self.requested,
            "used": self.used,
            "rejected": self.rejected,
            "late": self.late,
            "triggered": self.triggered,
            "compute_s_median": float(np.median(c)),
            "compute_s_max": float(np.max(c)),
            "iterations_median": float(np.median(self.iterations)) if self.iterations else 0.0,
            "margin_m_median": float(np.median(self.margins)) if self.margins else 0.0,
            "margin_m_max": float(np.max(self.margins)) if self.margins else 0.0,
            "rejections": self.reasons[:10],
        }


@dataclass(frozen=True, eq=False)
class SplicedPath:
    """A segment's path from ``t_s`` on: the new waypoints' spline on the old path parameter's
    law (``timing``: the segment's minimum-jerk u(t) over the same duration), handed over from
    the path flown before (``previous``) over ``blend_s``. Times are from the segment's start."""

    previous: Path
    timing: TimedPath
    spline: CubicSpline
    t_s: float
    blend_s: float

    def _new(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        T = self.timing
        tt = np.clip(t, 0.0, T.duration)
        s, ds, dds = minimum_jerk(tt / T.duration)
        u = T.length * s
        du = (T.length * ds / T.duration)[..., None]
        ddu = (T.length * dds / T.duration**2)[..., None]
        q1, q2 = self.spline(u, 1), self.spline(u, 2)
        return self.spline(u), q1 * du, q2 * du**2 + q1 * ddu

    def __call__(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        t = np.atleast_1d(np.asarray(t, dtype=float))
        q, qd, qdd = self._new(t)
        old = t < self.t_s + self.blend_s
        if not np.any(old):
            return q, qd, qdd
        # the quintic 0 -> 1 (its first two derivatives 0 at both ends)
        b, db, ddb = minimum_jerk(np.clip((t[old] - self.t_s) / self.blend_s, 0.0, 1.0))
        db, ddb = db / self.blend_s, ddb / self.blend_s**2
        p, pd, pdd = self.previous(t[old])
        n, nd, ndd = q[old], qd[old], qdd[old]
        w, dw, ddw = (1.0 - b)[:, None], -db[:, None], -ddb[:, None]
        e, ed, edd = p - n, pd - nd, pdd - ndd
        q[old] = n + w * e
        qd[old] = nd + w * ed + dw * e
        qdd[old] = ndd + w * edd + 2.0 * dw * ed + ddw * e
        return q, qd, qdd


def widened(
    problem: TrajOptProblem, margin: float, start: np.ndarray, end: np.ndarray, waypoints: int
) -> TrajOptProblem:
    """``problem`` from ``start`` to its goal at ``end`` in ``waypoints``, every pair kept
    ``margin`` apart (where wider than the problem's own distances) except where the start or
    the end is nearer: there, no nearer than the start and the end are (and never nearer than
    the problem's own distance), so that both ends stay valid."""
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
    pairs = {**problem.pair_safety, **caps}
    return dataclasses.replace(problem, start=start, options=options, pair_safety=pairs)


def _spline_on(X: np.ndarray, joint_names: Sequence[str], u0: float, u1: float) -> CubicSpline:
    """A cubic spline through ``X`` on a chord parameter (limit-normalized, as the reference's
    own) scaled onto [u0, u1]."""
    vmax = np.array([SPEED[joint_kind(j)] for j in joint_names])
    steps = np.max(np.abs(np.diff(X, axis=0)) / vmax, axis=1)
    steps = np.maximum(steps, 1e-9 * (u1 - u0 + 1.0))
    knots = np.concatenate([[0.0], np.cumsum(steps)])
    u = u0 + (u1 - u0) * knots / knots[-1]
    return CubicSpline(u, X, axis=0, bc_type="natural")


class _Segment:
    """What the replanner keeps of one segment: its problem, the trajectory now flown (the
    robot's joints) and where on the path each of its waypoints lies, and the path itself."""

    def __init__(self, ref: Any, problem: TrajOptProblem | None, n_robot: int):
        self.ref = ref
        path = ref.path
        replannable = (
            problem is not None
            and problem.vkc.nq == n_robot
            and path.spline is not None
            and path.length > 0.0
        )
        self.problem = problem if replannable else None
        if self.problem is not None:
            self.X = np.asarray(path.spline(path.knots), dtype=float)  # the waypoints
            self.knots = np.asarray(path.knots, dtype=float)
        self.path: Path = path


class Replanner:
    """Replans the segments of ``reference`` (whose planning problems are ``problems``, one a
    segment in the plan's order, None where there is none) as :mod:`this module
    <uamkit.sim.replanning>` says, with ``config``'s ``replan_*`` settings; ``clock`` times each replan (a replan slower than the
    latency is dropped as late; None: the latency is the model's, never late, so that a
    simulated run is the same on any machine)."""

    def __init__(
        self,
        reference: Reference,
        problems: Sequence[TrajOptProblem | None],
        config: SimConfig,
        joint_names: Sequence[str],
        clock: Callable[[], float] | None = None,
    ):
        if len(problems) != len(reference.segments):
            raise PlanningError(
                f"replanning: {len(problems)} planning problems for "
                f"{len(reference.segments)} segments"
            )
        n = reference.n_joints
        self.segments = [
            _Segment(s, p, n) for s, p in zip(reference.segments, problems, strict=True)
        ]
        self.reference, self.config, self.clock = reference, config, clock
        self.joint_names = tuple(joint_names)[:n]
        self.period = 1.0 / config.replan_hz if config.replan_hz > 0 else math.inf
        self.next_t = 0.0
        self.busy_until = -math.inf
        self.errors: collections.deque[tuple[float, float]] = collections.deque()
        self.stats = ReplanStats()

    def tick(self, t: float, p_measured: np.ndarray, refs: FlightSamples, row: int) -> bool:
        """At plan time ``t`` (row ``row`` of ``refs``) with the body measured at
        ``p_measured`` (in the plan's frame: less the grasp compensation's shift): replan if
        one is due (one at a time: none begins before the last one's splice time); True when
        a new reference was spliced into ``refs``."""
        error = float(np.linalg.norm(p_measured - refs.q[row, :3]))
        self.errors.append((t, error))
        while self.errors and self.errors[0][0] < t - ERROR_WINDOW_S:
            self.errors.popleft()
        if t < self.busy_until:
            return False
        threshold = self.config.replan_error_m
        triggered = threshold > 0 and error > threshold
        due = t >= self.next_t
        if not (due or triggered):
            return False
        if due:
            self.next_t = t + self.period
        return self._replan(t, refs, row, triggered and not due)

    def _replan(self, t: float, refs: FlightSamples, row: int, triggered: bool) -> bool:
        c = self.config
        t_s = t + c.replan_latency_s
        j = int(self.reference.segment_index(t_s))
        seg = self.segments[j]
        ref = seg.ref
        end = ref.t0 + ref.duration - MIN_REMAINING_S
        problem = seg.problem
        if problem is None or not ref.t0 <= t < t_s <= end:
            return False
        self.stats.requested += 1
        self.stats.triggered += int(triggered)
        self.busy_until = t_s
        wall, began = time.perf_counter(), self.clock() if self.clock is not None else 0.0
        x_s = seg.path(np.array([t_s - ref.t0]))[0][0]  # where the reference is then
        worst = max(e for _, e in self.errors)
        margin = problem.options.safety_distance_m + c.replan_margin_gain * worst
        new = self._solve(seg, problem, t_s - ref.t0, x_s, margin)
        self.stats.compute_s.append(time.perf_counter() - wall)
        if new is None:
            return False
        if self.clock is not None and self.clock() - began > c.replan_latency_s:
            self.stats.late += 1
            return False
        spline, X = new
        seg.path = SplicedPath(seg.path, ref.path, spline, t_s - ref.t0, c.replan_blend_s)
        seg.X, seg.knots = X, np.asarray(spline.x)
        self._rewrite(refs, j, t_s)
        self.stats.used += 1
        return True

    def _solve(
        self,
        seg: _Segment,
        problem: TrajOptProblem,
        tau: float,
        x_s: np.ndarray,
        margin: float,
    ) -> tuple[CubicSpline, np.ndarray] | None:
        """The segment's rest from ``x_s`` at ``tau`` into it, clear of the obstacles by
        ``margin`` (:func:`widened`): verified, its end the old one's; None where it does not
        verify (counted)."""
        path = seg.ref.path
        u_s = path.length * float(minimum_jerk(np.array(min(tau / path.duration, 1.0)))[0])
        at = float(np.interp(u_s, seg.knots, np.arange(len(seg.knots))))
        m = max(MIN_WAYPOINTS, math.ceil(len(seg.X) - at))
        self.stats.margins.append(margin)
        rest = widened(problem, margin, x_s, seg.X[-1], m)
        try:
            result = replan(rest, warm_seed(seg.X, x_s, at, m))
        except PlanningError as exc:
            self.stats.rejected += 1
            self.stats.reasons.append(str(exc)[:200])
            return None
        self.stats.iterations.append(result.iterations)
        X = np.array(result.trajectory, dtype=float)
        # the end held to the old one's (the next segment starts there), re-verified
        X += np.linspace(0.0, 1.0, m)[:, None] * (seg.X[-1] - X[-1])
        report = verify_problem(rest, X)
        if not report.ok:
            self.stats.rejected += 1
            self.stats.reasons.append("its end held to the plan's: " + report.summary()[:180])
            return None
        return _spline_on(X, self.joint_names, u_s, path.length), X

    def _rewrite(self, refs: FlightSamples, j: int, t_s: float) -> None:
        """The reference's samples from ``t_s`` to the end of segment ``j``'s hold, from its
        path now (the grasp compensation's shift of the body's position kept)."""
        seg = self.segments[j]
        ref = seg.ref
        rows = np.nonzero((refs.t >= t_s) & (refs.t < ref.t_end) & (refs.segment == j))[0]
        if len(rows) == 0:
            return
        shift = {
            "p": refs.p[rows] - refs.q[rows, :3],
            "v": refs.v[rows] - refs.qd[rows, :3],
            "a": refs.a[rows] - refs.qdd[rows, :3],
        }
        new = flight_samples(refs.t[rows], lambda t: seg.path(t - ref.t0), refs.segment[rows])
        for name in ("p", "v", "a", "R", "w", "dw", "q", "qd", "qdd"):
            getattr(refs, name)[rows] = getattr(new, name) + shift.get(name, 0.0)


__all__ = ["ReplanStats", "Replanner", "SplicedPath"]
