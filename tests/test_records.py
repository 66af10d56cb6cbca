"""Named kernel bundles: made from their fields alone, read by name in the kernels, and the
kernels' compiled entry points compute what numba's dispatcher does."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from uamkit.control.arm import ARM_GAINS, ArmGains, desired_acceleration_into
from uamkit.errors import UamkitError
from uamkit.records import bundle, compiled, pack


def test_a_bundle_has_every_field_or_is_refused():
    dtype, _ = bundle("a", "b", ("n", np.int64))
    p = pack(dtype, a=1.5, b=-2.0, n=7)
    assert p.shape == (1,) and (float(p[0]["a"]), float(p[0]["b"]), int(p[0]["n"])) == (
        1.5,
        -2.0,
        7,
    )
    with pytest.raises(UamkitError, match=r"missing \['b'\]"):
        pack(dtype, a=1.0, n=1)
    with pytest.raises(UamkitError, match=r"unknown \['c'\]"):
        pack(dtype, a=1.0, b=1.0, n=1, c=0.0)


def test_a_kernel_reads_its_bundle_by_name(rng):
    """Eq. (16) with the gains as a bundle: each gain acts on its own term."""
    g = ArmGains(k_m1=2.0, k_m2=3.0, k_m3=5.0, integral_limit=10.0)
    gains = pack(ARM_GAINS, **dataclasses.asdict(g), integrating=1.0)
    q_r, qd_r, qdd_r, q, qd = (rng.normal(size=3) for _ in range(5))
    integral, qdd = np.zeros(3), np.empty(3)
    desired_acceleration_into(q_r, qd_r, qdd_r, q, qd, integral, gains, 0.1, qdd)
    e = q_r - q
    np.testing.assert_allclose(integral, 0.1 * e)
    np.testing.assert_allclose(qdd, qdd_r + 2.0 * e + 3.0 * (qd_r - qd) + 5.0 * 0.1 * e)
    # held (the chain closed through the world): the integral stays, and still acts
    gains[0]["integrating"] = 0.0
    desired_acceleration_into(q_r, qd_r, qdd_r, q, qd, integral, gains, 0.1, qdd)
    np.testing.assert_allclose(integral, 0.1 * e)
    np.testing.assert_allclose(qdd, qdd_r + 2.0 * e + 3.0 * (qd_r - qd) + 5.0 * 0.1 * e)


def test_a_compiled_entry_point_computes_what_the_dispatcher_does(rng):
    from uamkit.sim.kernels import mocap_sample

    xpos, xmat = rng.normal(size=(3, 3)), rng.normal(size=(3, 9))
    qvel, n = rng.normal(size=12), 0.01 * rng.normal(size=12)
    fast = compiled(mocap_sample)
    for a, b in zip(
        mocap_sample(xpos, xmat, qvel, 1, 2, n), fast(xpos, xmat, qvel, 1, 2, n), strict=True
    ):
        np.testing.assert_array_equal(a, b)
