"""Replanning in flight: the rest of the segment being flown re-optimized, with the clearance
the world is taking from it, and spliced into the reference without a jump.

On a fixed period (``SimConfig.replan_hz``), and at once where the tracking error exceeds
``replan_error_m``, the :class:`Replanner` re-optimizes the rest of the segment being flown
from where the reference will be at the splice time ``t + replan_latency_s`` (when the new
reference can be flown: the replan's latency), with the segment's own planning problem,
warm-started from the trajectory being flown (:func:`uamkit.planning.solver.replan`,
:func:`~uamkit.planning.solver.warm_seed`), and the plan's clearance margin, or (with
``replan_margin_gain`` above 0, off by default) one that grows with the largest tracking error
of the last second (that gain times it, over the plan's safety distance;
:func:`uamkit.planning.margins.widened`): the rest of the motion keeping away from the
obstacles by what the air is pushing the platform by. Where the segment's start or end is
nearer an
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
the loop flies them and logs them as it does any reference; they are rewritten as the flight
comes near them, 0.3 s of them at a time (the whole of a long segment at once took a
real-time tick 10-30 ms on a loaded 2-core machine).

The replan starts where the reference will be, not where the platform is measured: a
reference re-anchored on the measured state every replan, behind the latency, feeds the
tracking error back into the reference. Measured on the drawer in the ``moderate`` preset
(replans at 5 Hz, 0.1 s latency), re-anchoring the whole state made the attitude error grow
by a factor of 1.3 to 1.6 each replan until the platform struck the table; re-anchoring the
position alone cut the flown clearance of one seed from 8.0 to 4.8 mm and struck the table on
the other.

Which segments replan: every segment with a planning problem, an articulation only with
``replan_articulations`` (off by default: in the ``moderate`` preset, replanning the drawer's
opening and closing cut the fingers' clearance on the drawer's front from 5.5-9.8 mm to
0.9-12.9 mm, one flight of 12 striking it, where the cabinet's ``severe`` flights gained 2
of 12). A free flight or a carry (the object rigidly held) starts where the reference will
be at the splice time. An articulation
(its chain closed through the object's joints: a drawer opened, a door closed) starts at its
plan's first waypoint at or after that time, a state the plan verified on the chain (the
reference between waypoints is a spline, off the chain by millimetres), and is replanned with
the chain's closure as it was planned; its margin widens the robot's pairs only, since the
pairs of the moved object against the world follow its joint, which no replan changes.

A replan also begins at once where the platform is measured more than ``replan_clearance_m``
inside the clearance its plan keeps (off by default): its estimated configuration (the body's
pose in the plan's frame, the arm's joints) against the scene of the segment's planning
problem, each pair's distance less the one the plan keeps it at
(:meth:`LocalSolver.shortfall`); the clearance a gust is taking is answered without waiting
for the period. It is checked while no replan is pending, on the segments that replan (an
articulation's, whose object the loop does not measure, not). The replan is the period's: from
where the reference will be, with the margin of ``replan_margin_gain`` (:func:`widened`: no
pair asked for more than the rest's ends keep of it, the pairs the plan keeps nearer than its
safety distance not widened); measured, that does not by itself give back the clearance a push
takes (the documentation: control, replanning in flight).

Where each replan is solved is apart from this policy (:class:`RestSolver`): the simulator
solves it at once (:class:`LocalSolver`), a rig in a process beside its loop
(:mod:`uamkit.rig.replan`).
"""

from __future__ import annotations

import collections
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np
import pinocchio as pin
from scipy.interpolate import CubicSpline

from uamkit.errors import PlanningError
from uamkit.planning.collision import CollisionModel
from uamkit.planning.margins import reoptimized_wider
from uamkit.planning.problem import TrajOptProblem
from uamkit.planning.solver import warm_seed
from uamkit.sim.config import ReplanSettings
from uamkit.sim.reference import FlightSamples, Reference, flight_samples
from uamkit.trajectory import SPEED, TimedPath, joint_kind, minimum_jerk

MIN_REMAINING_S = 0.5  # a segment with less of its motion left than this is not replanned
# nor one whose motion ends where the gripper closes or opens (an approach to a grasp, a
# bulb's insertion before it is let go) with less than this left: a splice there puts its
# transient into the grasp or the release (measured, the light bulb in the severe preset: the
# insertion replanned 0.9 s before the release let the bulb go 18-23 mm off the socket's axis,
# 2-6 mm without; with this, as without). It has a cost: in the moderate preset those late
# replans brought the bulb back onto the axis, and its campaign holds 94 of 100 with this, 98
# without (the documentation: campaigns)
MIN_BEFORE_GRIPPER_S = 1.2
MIN_WAYPOINTS = 5  # the fewest waypoints of a replanned rest
ERROR_WINDOW_S = 1.0  # the margin grows with the largest tracking error over the last this
# a splice's reference samples are rewritten as the flight comes within REWRITE_AHEAD_S of
# the first not yet rewritten, REWRITE_CHUNK_S of them at a time
REWRITE_AHEAD_S, REWRITE_CHUNK_S = 0.05, 0.3


Path = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray]]


@dataclass
class ReplanStats:
    """What the replanner did (``summary.json``'s ``replanning``)."""

    requested: int = 0  # replans begun (a segment's rest long enough, its chain the robot's)
    used: int = 0  # verified and spliced in
    rejected: int = 0  # did not verify (the reference flown on as it was)
    late: int = 0  # took longer than the latency allowed (dropped)
    triggered: int = 0  # of those begun, begun at once by the tracking error
    clearance_triggered: int = 0  # of those begun, begun at once by the clearance measured
    shortfall_m: list[float] = field(default_factory=list)  # each clearance trigger's shortfall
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
            "clearance_triggered": self.clearance_triggered,
            "shortfall_m_max": float(np.max(self.shortfall_m)) if self.shortfall_m else 0.0,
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


def path_time(path: TimedPath, u: float) -> float:
    """When (from the segment's start) ``path``'s parameter reaches ``u``: its minimum-jerk
    law inverted (by bisection: the law rises monotonically)."""
    target = min(max(u / path.length, 0.0), 1.0)
    lo, hi = 0.0, 1.0
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        if float(minimum_jerk(np.array(mid))[0]) < target:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi) * path.duration


def _spline_on(X: np.ndarray, joint_names: Sequence[str], u0: float, u1: float) -> CubicSpline:
    """A cubic spline through ``X`` on a chord parameter (limit-normalized, as the reference's
    own) scaled onto [u0, u1]."""
    vmax = np.array([SPEED[joint_kind(j)] for j in joint_names])
    steps = np.max(np.abs(np.diff(X, axis=0)) / vmax, axis=1)
    steps = np.maximum(steps, 1e-9 * (u1 - u0 + 1.0))
    knots = np.concatenate([[0.0], np.cumsum(steps)])
    u = u0 + (u1 - u0) * knots / knots[-1]
    return CubicSpline(u, X, axis=0, bc_type="natural")


@dataclass(frozen=True, eq=False)
class RestJob:
    """A replan asked of a :class:`RestSolver`: segment ``segment``'s rest from ``start`` (where
    the reference will be at the splice time) to the end of ``X`` (the waypoints flown now),
    in ``waypoints``, warm-started from ``X`` from ``at`` on (a fractional index into it), kept
    ``margin`` from the obstacles (:func:`widened`). ``id`` tells its answer from others'."""

    id: int
    segment: int
    start: np.ndarray
    X: np.ndarray
    at: float
    waypoints: int
    margin: float


@dataclass(frozen=True, eq=False)
class RestAnswer:
    """A :class:`RestJob`'s answer: the rest's waypoints ``X``, verified, its end the job's
    (None: refused, ``reason`` says why), the solver's iterations and the wall time taken."""

    id: int
    X: np.ndarray | None
    iterations: int
    compute_s: float
    reason: str = ""


def solve_rest(problem: TrajOptProblem, job: RestJob) -> RestAnswer:
    """``job`` solved with ``problem`` (its segment's planning problem), warm-started: the
    rest's end held to the old one's (the next segment starts there) and the whole verified by
    the independent verifier."""
    t0 = time.perf_counter()
    warm = warm_seed(job.X, job.start, job.at, job.waypoints)
    try:
        _, result, X = reoptimized_wider(problem, job.margin, job.start, job.X[-1], warm)
    except PlanningError as exc:
        took = exc.result.iterations if exc.result is not None else 0
        return RestAnswer(job.id, None, took, time.perf_counter() - t0, str(exc)[:200])
    return RestAnswer(job.id, X, result.iterations, time.perf_counter() - t0)


def replannable(problem: TrajOptProblem | None, n_robot: int) -> bool:
    """Whether a segment planned as ``problem`` replans: its chain is the robot's (free flight,
    a carry with the object rigidly held) or the robot's closed through an articulated
    object's joints (an articulation, replanned with the chain's closure as it was planned)."""
    return problem is not None and problem.vkc.nq >= n_robot


@runtime_checkable
class RestSolver(Protocol):
    """Where a :class:`Replanner`'s jobs are solved: ``replannable`` (one flag a segment, in
    the plan's order) and ``safety_m`` (each segment's safety distance as planned), ``submit``
    a job (returns at once), ``poll`` for its answer (None: not yet; only the last job
    submitted is answered), ``busy`` while one is being solved (no job is begun then: it
    would wait behind it)."""

    @property
    def replannable(self) -> Sequence[bool]: ...

    @property
    def safety_m(self) -> Sequence[float]: ...

    def submit(self, job: RestJob) -> None: ...

    def poll(self) -> RestAnswer | None: ...

    def busy(self) -> bool:
        """Whether a job is still being solved (the last one's, or one given up as late)."""
        ...


class LocalSolver:
    """Solves each job as it is submitted, in the caller's process, with the segments'
    planning problems (the simulator's: a replan's latency is then the model's)."""

    def __init__(self, problems: Sequence[TrajOptProblem | None], n_robot: int):
        self.problems = list(problems)
        self.replannable = [replannable(p, n_robot) for p in self.problems]
        self.safety_m = [0.0 if p is None else p.options.safety_distance_m for p in self.problems]
        self._answer: RestAnswer | None = None
        self._collision: dict[int, tuple[CollisionModel, pin.Data]] = {}

    def shortfall(self, segment: int, q: np.ndarray) -> float:
        """How far (m) the robot at ``q`` (its chain's configuration in segment ``segment``'s
        problem) is inside the clearance that problem keeps: the largest of each pair's
        distance to keep less its distance (0 where every pair keeps its own)."""
        if segment not in self._collision:
            problem = self.problems[segment]
            if problem is None:
                raise PlanningError(f"replanning: segment {segment} has no planning problem")
            model = CollisionModel(
                problem.vkc, problem.options.safety_distance_m, problem.pair_safety
            )
            self._collision[segment] = (model, problem.vkc.model.createData())
        model, data = self._collision[segment]
        pin.framesForwardKinematics(model.model, data, np.asarray(q, dtype=float))
        model.update(data)
        return max((float(model.safety[n.pair]) - n.distance for n in model.near(0.0)), default=0.0)

    def submit(self, job: RestJob) -> None:
        problem = self.problems[job.segment]
        if problem is None:  # the replanner asks only of the segments that replan
            raise PlanningError(f"replanning: segment {job.segment} has no planning problem")
        self._answer = solve_rest(problem, job)

    def poll(self) -> RestAnswer | None:
        answer, self._answer = self._answer, None
        return answer

    def busy(self) -> bool:
        return False  # each job is solved as it is submitted


class _Segment:
    """What the replanner keeps of one segment: whether it replans, the trajectory now flown
    (``W``: every joint of its chain, an articulated object's after the robot's; ``X``: the
    robot's) and where on the path each of its waypoints lies, the path itself, and whether
    the gripper closes or opens as its motion ends (``grips``: replans stop
    MIN_BEFORE_GRIPPER_S before)."""

    def __init__(
        self, ref: Any, replans: bool, n_robot: int, articulations: bool, grips: bool = False
    ):
        self.ref, self.grips = ref, grips
        path = ref.path
        W = ref.waypoints
        self.articulated = W is not None and W.shape[1] > n_robot
        self.replans = (
            replans
            and (articulations or not self.articulated)
            and path.spline is not None
            and path.length > 0.0
        )
        if self.replans:
            self.X = np.asarray(path.spline(path.knots), dtype=float)  # the waypoints
            self.W = np.array(W, dtype=float) if self.articulated else self.X
            self.knots = np.asarray(path.knots, dtype=float)
        self.path: Path = path


@dataclass(frozen=True, eq=False)
class _Pending:
    """A job submitted and not yet answered: its splice time (plan time), where on the path it
    starts, and the clock's reading as it was submitted."""

    job: RestJob
    t_s: float
    u_s: float
    began: float
    trigger: str = "period"  # why it was begun: the period, the tracking error, the clearance


class Replanner:
    """Replans the segments of ``reference`` as :mod:`this module <uamkit.sim.replanning>`
    says, with ``config``'s ``replan_*`` settings; ``solver`` solves each replan
    (:class:`RestSolver`), or is the segments' planning problems (one a segment in the plan's
    order, None where there is none), solved in this process (:class:`LocalSolver`).
    A replan whose answer arrives at or after its splice time is dropped as late; ``clock``
    also times each one (slower than the latency: late; None: never late by the clock, so
    that a simulated run is the same on any machine). ``log`` is told each replan's outcome
    (plan time ``t_plan``, ``segment``, ``outcome``: used, rejected or late, ``margin_m``,
    ``compute_s``, ``reason``, ``trigger``: what began it): a flight's log says when the
    reference flew on as it was."""

    def __init__(
        self,
        reference: Reference,
        solver: RestSolver | Sequence[TrajOptProblem | None],
        config: ReplanSettings,
        joint_names: Sequence[str],
        clock: Callable[[], float] | None = None,
        log: Callable[[dict[str, Any]], None] | None = None,
    ):
        n = reference.n_joints
        if not isinstance(solver, RestSolver):
            solver = LocalSolver(solver, n)
        if len(solver.replannable) != len(reference.segments):
            raise PlanningError(
                f"replanning: {len(solver.replannable)} planning problems for "
                f"{len(reference.segments)} segments"
            )
        self.solver = solver
        self._shortfall = getattr(solver, "shortfall", None)
        if config.replan_clearance_m > 0 and self._shortfall is None:
            raise PlanningError(
                "replan_clearance_m: this replanner's solver measures no clearance (a rig's "
                "replans are solved beside its loop); set it to 0"
            )
        after = [*reference.segments[1:], None]  # the segment each one hands over to
        self.segments = [
            _Segment(
                s,
                r,
                n,
                config.replan_articulations,
                any(e.at == "end" for e in s.events)
                or (a is not None and any(e.at == "start" for e in a.events)),
            )
            for s, r, a in zip(reference.segments, solver.replannable, after, strict=True)
        ]
        self.reference, self.config, self.clock = reference, config, clock
        self.log = log
        self.joint_names = tuple(joint_names)[:n]
        self.period = 1.0 / config.replan_hz if config.replan_hz > 0 else math.inf
        self.next_t = 0.0
        self.busy_until = -math.inf
        self.pending: _Pending | None = None
        self.stale: tuple[int, float] | None = None  # (segment, from when) not yet rewritten
        self.jobs = 0
        self.errors: collections.deque[tuple[float, float]] = collections.deque()
        self.stats = ReplanStats()

    def tick(
        self,
        t: float,
        p_measured: np.ndarray,
        refs: FlightSamples,
        row: int,
        q_measured: np.ndarray | None = None,
    ) -> bool:
        """At plan time ``t`` (row ``row`` of ``refs``) with the body measured at
        ``p_measured`` (in the plan's frame: less the grasp compensation's shift), and the
        robot's planning joints so measured ``q_measured`` (for the clearance trigger; None:
        not checked): take the answer of the replan pending, if it has come, and begin one if
        one is due or triggered (one at a time: none begins before the last one's splice
        time); True when a new reference was spliced into ``refs``."""
        error = float(np.linalg.norm(p_measured - refs.q[row, :3]))
        self.errors.append((t, error))
        while self.errors and self.errors[0][0] < t - ERROR_WINDOW_S:
            self.errors.popleft()
        if self.stale is not None and self.stale[1] < t + REWRITE_AHEAD_S:
            self._rewrite(refs, t + REWRITE_CHUNK_S)
        spliced = self._collect(t, refs)
        if self.pending is not None or t < self.busy_until or self.solver.busy():
            return spliced
        threshold = self.config.replan_error_m
        triggered = threshold > 0 and error > threshold
        due = t >= self.next_t
        short = 0.0
        if not (due or triggered) and q_measured is not None:
            short = self._clearance_shortfall(t, q_measured)
        if not (due or triggered or short > 0):
            return spliced
        if due:
            self.next_t = t + self.period
        trigger = "period" if due else "error" if triggered else "clearance"
        if self._begin(t, trigger, short):
            spliced = self._collect(t, refs) or spliced
        return spliced

    @property
    def checks_clearance(self) -> bool:
        """Whether :meth:`tick` wants the measured configuration (the clearance trigger is on)."""
        return self.config.replan_clearance_m > 0

    def _clearance_shortfall(self, t: float, q: np.ndarray) -> float:
        """How far the robot measured at ``q`` is inside the clearance of the segment flown at
        ``t``, where that is more than ``replan_clearance_m`` (else 0, as where the trigger is
        off or the segment does not replan or is an articulation)."""
        limit = self.config.replan_clearance_m
        if limit <= 0 or self._shortfall is None:
            return 0.0
        j = int(self.reference.segment_index(t))
        seg = self.segments[j]
        if not seg.replans or seg.articulated:
            return 0.0
        short = float(self._shortfall(j, q))
        return short if short > limit else 0.0

    def _begin(self, t: float, trigger: str = "period", short: float = 0.0) -> bool:
        """Submit a replan of the rest of the segment flown at the splice time (``t`` plus the
        latency; for an articulation, its next waypoint), if that segment replans and has
        enough of its motion left then; ``trigger`` says why (the period, the tracking error,
        the clearance: ``short`` inside it)."""
        c = self.config
        j = int(self.reference.segment_index(t + c.replan_latency_s))
        seg = self.segments[j]
        rest = self._rest(seg, t + c.replan_latency_s) if seg.replans else None
        if rest is None or not seg.ref.t0 <= t:
            return False
        t_s, x_s, u_s, at, m = rest
        self.stats.requested += 1
        self.stats.triggered += int(trigger == "error")
        if trigger == "clearance":
            self.stats.clearance_triggered += 1
            self.stats.shortfall_m.append(short)
        self.busy_until = t_s
        worst = max(e for _, e in self.errors)
        margin = self.solver.safety_m[j] + c.replan_margin_gain * worst
        self.stats.margins.append(margin)
        self.jobs += 1
        job = RestJob(self.jobs, j, x_s, seg.W, at, m, margin)
        began = self.clock() if self.clock is not None else 0.0
        self.pending = _Pending(job, t_s, u_s, began, trigger)
        self.solver.submit(job)
        return True

    def _rest(
        self, seg: _Segment, t_s: float
    ) -> tuple[float, np.ndarray, float, float, int] | None:
        """Where segment ``seg``'s rest starts for a splice at ``t_s``: (the splice time, the
        state there, the path parameter there, the fractional waypoint, the rest's waypoints),
        None where too little of its motion is left (:data:`MIN_REMAINING_S`, or
        :data:`MIN_BEFORE_GRIPPER_S` where the gripper closes or opens as it ends). A free
        segment starts where the reference is at ``t_s``; an articulation at its first
        waypoint at or after it (a state the plan verified on the chain: between waypoints the
        spline leaves the chain)."""
        ref, path = seg.ref, seg.ref.path
        end = ref.t0 + ref.duration - (MIN_BEFORE_GRIPPER_S if seg.grips else MIN_REMAINING_S)
        tau = t_s - ref.t0
        u_s = path.length * float(minimum_jerk(np.array(min(tau / path.duration, 1.0)))[0])
        at = float(np.interp(u_s, seg.knots, np.arange(len(seg.knots))))
        if seg.articulated:  # (replanned only with replan_articulations)
            k = math.ceil(at - 1e-9)
            if len(seg.W) - k < MIN_WAYPOINTS:
                return None
            u_s, at = float(seg.knots[k]), float(k)
            t_s = ref.t0 + path_time(path, u_s)
            if t_s > end:
                return None
            return t_s, seg.W[k].copy(), u_s, at, len(seg.W) - k
        if t_s > end:
            return None
        x_s = seg.path(np.array([tau]))[0][0]  # where the reference is then
        return t_s, x_s, u_s, at, max(MIN_WAYPOINTS, math.ceil(len(seg.X) - at))

    def _collect(self, t: float, refs: FlightSamples) -> bool:
        """The pending replan's answer, if it has come: spliced in where it verified and came
        before its splice time (and within the latency on the clock); True where it was."""
        pending = self.pending
        if pending is None:
            return False
        answer = self.solver.poll()
        if answer is None:
            if t >= pending.t_s:
                self._outcome(t, pending, "late", 0.0, "no answer by its splice time")
            return False
        self.stats.compute_s.append(answer.compute_s)
        if answer.X is None:
            self.stats.reasons.append(answer.reason)
            return self._outcome(t, pending, "rejected", answer.compute_s, answer.reason)
        self.stats.iterations.append(answer.iterations)
        c = self.config
        took = self.clock() - pending.began if self.clock is not None else 0.0
        if t >= pending.t_s or took > c.replan_latency_s:
            return self._outcome(
                t, pending, "late", answer.compute_s, "answered after its splice time"
            )
        j = pending.job.segment
        seg = self.segments[j]
        ref = seg.ref
        n = len(self.joint_names)
        spline = _spline_on(answer.X[:, :n], self.joint_names, pending.u_s, ref.path.length)
        self._rewrite(refs, pending.t_s)  # the last splice's samples before this one's
        seg.path = SplicedPath(seg.path, ref.path, spline, pending.t_s - ref.t0, c.replan_blend_s)
        seg.W, seg.X, seg.knots = answer.X, answer.X[:, :n], np.asarray(spline.x)
        self.stale = (j, pending.t_s)
        return self._outcome(t, pending, "used", answer.compute_s, "")

    def _outcome(
        self, t: float, pending: _Pending, outcome: str, compute_s: float, why: str
    ) -> bool:
        """The pending replan ended as ``outcome`` (used, rejected, late): counted and logged;
        True where it was used."""
        self.pending = None
        setattr(self.stats, outcome, getattr(self.stats, outcome) + 1)
        if self.log is not None:
            job = pending.job
            self.log(
                {
                    "t_plan": t,
                    "segment": job.segment,
                    "outcome": outcome,
                    "trigger": pending.trigger,
                    "margin_m": job.margin,
                    "compute_s": compute_s,
                    "reason": why,
                }
            )
        return outcome == "used"

    def _rewrite(self, refs: FlightSamples, until: float) -> None:
        """The reference's samples of the last splice (segment ``j`` from the first time not
        yet rewritten, to the end of its hold) before ``until``, from its path now (the grasp
        compensation's shift of the body's position kept). A splice's samples are rewritten as
        the flight comes near them (within :data:`REWRITE_AHEAD_S`), a chunk at a time, so that
        no tick pays for a whole segment's."""
        if self.stale is None:
            return
        j, t_from = self.stale
        seg = self.segments[j]
        ref = seg.ref
        t_to = min(until, ref.t_end)
        self.stale = None if t_to >= ref.t_end else (j, t_to)
        rows = np.nonzero((refs.t >= t_from) & (refs.t < t_to) & (refs.segment == j))[0]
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

    def flush(self, refs: FlightSamples) -> None:
        """Every sample of the last splice rewritten now (for a reader of the whole
        reference)."""
        self._rewrite(refs, math.inf)


__all__ = [
    "LocalSolver",
    "ReplanStats",
    "Replanner",
    "RestAnswer",
    "RestJob",
    "RestSolver",
    "SplicedPath",
    "replannable",
    "solve_rest",
]
