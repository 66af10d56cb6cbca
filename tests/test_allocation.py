"""Control allocation: exact wrench inside the feasible set, sensible saturation outside, limits
respected, jets kept out of the downwash cones."""

from __future__ import annotations

import numpy as np
import pytest

from uamkit.control.allocation import (
    ALLOCATORS,
    DownwashAwareAllocator,
    NullspaceAllocator,
    PseudoInverseAllocator,
)
from uamkit.models.params import default_params
from uamkit.spatial import rpy_to_matrix

P = default_params()
WEIGHT = P.total_mass_kg * P.gravity_m_s2
DT = 0.01


def _hover_wrench(R_WB: np.ndarray, extra: np.ndarray | None = None) -> np.ndarray:
    u = np.concatenate([R_WB.T @ np.array([0.0, 0.0, WEIGHT]), np.zeros(3)])
    return u if extra is None else u + extra


def _settle(alloc, u, calls=200):
    r = None
    for _ in range(calls):
        r = alloc.allocate(u, DT)
    return r


@pytest.mark.parametrize("name", list(ALLOCATORS))
def test_round_trip_inside_the_feasible_set(name, rng):
    """W F(T, alpha, beta) = u for wrenches the platform can make, at many attitudes."""
    alloc = ALLOCATORS[name](P)
    for _ in range(8):
        R = rpy_to_matrix(rng.uniform(-0.6, 0.6, 3))
        u = _hover_wrench(R, np.concatenate([rng.normal(0, 1.0, 3), rng.normal(0, 0.05, 3)]))
        r = _settle(alloc, u)
        assert not r.saturated
        np.testing.assert_allclose(r.wrench, u, atol=1e-6)
        np.testing.assert_allclose(alloc.W @ r.forces.ravel(), u, atol=1e-6)
        np.testing.assert_allclose(alloc.forces_of(r.command), r.forces, atol=1e-12)


def test_upside_down_is_allocated_too():
    """Flipped (Task 1), the quadcopters turn their thrust back up through their gimbals: the
    wrench is met and no generator pushes down by more than 1 % of the weight (those stuck at
    their twist limit carry less)."""
    alloc = NullspaceAllocator(P)
    R = rpy_to_matrix([np.pi - 0.1, 0.0, 0.0])
    u = _hover_wrench(R)
    for k in range(1, 800):  # rotate the request gradually, as a flip does, then hold it
        Rk = rpy_to_matrix([(np.pi - 0.1) * min(1.0, k / 300), 0.0, 0.0])
        r = alloc.allocate(_hover_wrench(Rk), DT)
    # two generators end at their twist limit, where the step is met to second order
    np.testing.assert_allclose(r.wrench, u, atol=1e-4)
    world = R @ r.forces.T
    assert np.all(world[2] > -0.01 * WEIGHT)
    assert np.sum(world[2] > 0.25 * WEIGHT / 4) >= 2


@pytest.mark.parametrize(
    "cls", [PseudoInverseAllocator, NullspaceAllocator, DownwashAwareAllocator]
)
def test_saturation_outside_the_feasible_set(cls):
    """A request beyond the maximum thrust is capped at the limits, flagged, and pushes the same way."""
    alloc = cls(P)
    u = np.array([0.0, 0.0, 80.0, 0.0, 0.0, 0.0])
    r = _settle(alloc, u, 50)
    assert r.saturated
    assert np.all(r.command.thrust <= alloc.limits.thrust_max_n + 1e-9)
    assert r.wrench[2] == pytest.approx(4 * alloc.limits.thrust_max_n, rel=0.02)
    assert np.hypot(r.wrench[0], r.wrench[1]) < 0.01 * r.wrench[2]  # within 0.6 deg of straight up


def test_nullspace_respects_thrust_range_and_rate_limits(rng):
    """Thrust stays within its range and every gimbal moves at most rate * dt per call."""
    alloc = NullspaceAllocator(P)
    lim = alloc.limits
    prev = alloc.previous
    for k in range(300):
        R = rpy_to_matrix([0.8 * np.sin(k / 40), 0.5 * np.cos(k / 55), 0.0])
        u = _hover_wrench(R, np.concatenate([rng.normal(0, 2.0, 3), rng.normal(0, 0.2, 3)]))
        r = alloc.allocate(u, DT)
        c = r.command
        assert np.all(c.thrust >= lim.thrust_min_n - 1e-9) and np.all(
            c.thrust <= lim.thrust_max_n + 1e-9
        )
        # the projection onto W F = u may add a hair to the linearized step
        assert np.all(np.abs(c.alpha - prev.alpha) <= lim.gimbal_rate_rad_s * DT * 1.05 + 1e-6)
        assert np.all(np.abs(c.beta - prev.beta) <= lim.gimbal_rate_rad_s * DT * 1.05 + 1e-6)
        prev = c


def test_relaxed_step_is_the_qp_solution_where_no_limit_binds(rng):
    """The closed-form step (limits dropped) that the allocator takes when it lands inside the
    limits equals what the QP solver finds with them; where a limit binds, the QP's step
    differs and lies inside."""
    from uamkit.control.allocation import kernels

    alloc = NullspaceAllocator(P)
    lim = alloc.limits
    checked = {"inside": 0, "binding": 0}
    _settle(alloc, _hover_wrench(np.eye(3)))
    for k in range(60):
        # a slowly turning request first (inside the limits), then jumps (the rates bind)
        R = rpy_to_matrix([0.2 * np.sin(k / 30), 0.1 * np.sin(k / 40), 0.0])
        extra = rng.normal(0, 0.01 if k < 30 else 3.0, 6)
        u = _hover_wrench(R, extra * [1, 1, 1, 0.05, 0.05, 0.05])
        cmd = alloc.previous
        F0 = alloc.forces_of(cmd).ravel()
        J = alloc.force_jacobian(cmd)
        F_star = alloc.W_pinv @ u
        lo, hi = kernels.step_bounds(
            cmd.thrust, cmd.alpha, cmd.beta, lim.thrust_min_n, lim.thrust_max_n,
            lim.gimbal_rate_rad_s * DT, lim.gimbal_range_rad,
            min(lim.gimbal_range_rad, lim.twist_limit_rad), 0.2,
        )  # fmt: skip
        d, s, inside = kernels.relaxed_step(
            J, alloc.W, F0, F_star, u, alloc._step_weights, alloc.force_weight,
            alloc.slack_weight, lo, hi,
        )  # fmt: skip
        d_qp, s_qp = alloc._solve_qp(J, F0, F_star, u, lo, hi)
        assert inside == bool(np.all(d >= lo - 1e-12) and np.all(d <= hi + 1e-12))
        if inside:
            np.testing.assert_allclose(d_qp, d, atol=1e-6)
            np.testing.assert_allclose(s_qp, s, atol=1e-6)
            checked["inside"] += 1
        else:
            assert np.all(d_qp >= lo - 1e-7) and np.all(d_qp <= hi + 1e-7)
            checked["binding"] += 1
        alloc.allocate(u, DT)
    assert checked["inside"] >= 10 and checked["binding"] >= 10, checked


def test_tilting_winds_past_half_a_turn():
    """The tilting joints are continuous: rolled a full turn about the x axis, the generators
    whose tilting axis is x follow it past +-pi (no stop at the range end) and the wrench is
    met all the way (to a few mN where the other two sit at their twist limit)."""
    alloc = NullspaceAllocator(P)
    assert alloc.limits.gimbal_range_rad == np.inf
    x_axis = [i for i in range(alloc.n) if abs(alloc.Rz[i][0, 0]) > 0.99]  # tilting about x
    assert len(x_axis) == 2
    worst = 0.0
    for k in range(1, 1201):  # 2 pi in 12 s
        R = rpy_to_matrix([2 * np.pi * k / 1200, 0.0, 0.0])
        r = alloc.allocate(_hover_wrench(R), DT)
        worst = max(worst, float(np.linalg.norm(r.wrench - _hover_wrench(R))))
    assert worst < 0.01
    assert np.all(np.abs(r.command.alpha[x_axis]) > 1.9 * np.pi)  # a whole turn, wound on


def test_a_limited_gimbal_range_is_respected():
    """A platform whose tilting gimbals stop short of a full turn (range 0.6 rad) gets tilting
    and twisting angles within that range, even when the request asks for more."""
    import dataclasses

    params = dataclasses.replace(
        P, generator=dataclasses.replace(P.generator, gimbal_range_rad=0.6)
    )
    alloc = NullspaceAllocator(params)
    assert alloc.limits.gimbal_range_rad == pytest.approx(0.6)
    worst = 0.0
    for k in range(1, 401):
        R = rpy_to_matrix([1.2 * min(1.0, k / 200), 0.0, 0.0])  # beyond what 0.6 rad can hold
        r = alloc.allocate(_hover_wrench(R), DT)
        worst = max(worst, float(np.max(np.abs(np.r_[r.command.alpha, r.command.beta]))))
    assert worst <= 0.6 + 1e-12
    assert r.saturated


def test_the_compiled_step_equals_the_python_hook(rng):
    """The downwash-aware allocation runs its target shift inside the compiled step; the same
    allocator with the shift routed through Python (a subclass overriding ``target_shift``,
    which the compiled step cannot see) gives the same commands, through tilts where the jets
    matter and the gradient is not zero."""
    from uamkit.control.allocation.downwash import DownwashAwareAllocator

    class ViaPython(DownwashAwareAllocator):
        def target_shift(self, F0):
            return super().target_shift(F0)

    fast, slow = DownwashAwareAllocator(P), ViaPython(P)
    assert fast._compiled_shift and not slow._compiled_shift
    moved = 0.0
    for k in range(150):
        R = rpy_to_matrix([1.6 * np.sin(k / 60), 0.3 * np.sin(k / 45), 0.0])
        u = _hover_wrench(R, rng.normal(0, 0.2, 6) * [1, 1, 1, 0.05, 0.05, 0.05])
        a, b = fast.allocate(u, DT), slow.allocate(u, DT)
        np.testing.assert_allclose(a.command.as_vector(), b.command.as_vector(), atol=1e-9)
        moved = max(moved, np.abs(fast.target_shift(a.forces.ravel())).max())
    assert moved > 0.1  # the shift was at work
