"""Disturbance models against their specifications: the Dryden filters' variance, spectrum and
autocorrelation (MIL-F-8785C), and the jet model's centreline speed, width and thrust loss."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.signal import welch

from uamkit.errors import ParameterError
from uamkit.models import aero
from uamkit.models.aero import B_D, S0, SPREAD, JetModel
from uamkit.sim.wind import KNOT, DrydenParams, DrydenTurbulence, psd

DT, V = 0.01, 4.0  # s, m/s


@pytest.fixture(scope="module")
def gusts():
    params = DrydenParams.low_altitude(2.0, "moderate")
    turb = DrydenTurbulence(params, V, DT, np.random.default_rng(5))
    return params, turb.sample(300_000)  # 50 min of gusts


def test_low_altitude_parameters_follow_the_specification():
    p = DrydenParams.low_altitude(2.0, "light")
    h = 2.0 / 0.3048
    k = 0.177 + 0.000823 * h
    assert p.sigma[2] == pytest.approx(0.1 * 15 * KNOT)
    assert p.sigma[0] == pytest.approx(p.sigma[2] / k**0.4)
    assert p.length[0] == pytest.approx(h / k**1.2 * 0.3048) and p.length[2] == 2.0
    with pytest.raises(ParameterError, match="intensity"):
        DrydenParams.low_altitude(2.0, "gale")


def test_dryden_variance_is_the_intensity_squared(gusts):
    """Over a long seeded sample each channel's variance is sigma^2 within 7 % (the sample of
    50 minutes holds about 100 correlation times of the slowest channel)."""
    params, g = gusts
    np.testing.assert_allclose(g.var(axis=0), np.square(params.sigma), rtol=0.07)
    assert np.all(np.abs(g.mean(axis=0)) < 0.1 * np.asarray(params.sigma))


def test_dryden_spectrum_matches_the_specification(gusts):
    """Welch's estimate (one-sided, per Hz) against the specification's spectrum at frequencies
    from 0.05 to 5 Hz, averaged over octave bands: within 15 %."""
    params, g = gusts
    f, P = welch(g.T, fs=1.0 / DT, nperseg=8192, axis=-1)
    spec = psd(params, V, 2 * math.pi * f) * 2 * math.pi  # per rad/s -> per Hz
    for lo in (0.05, 0.1, 0.2, 0.4, 0.8, 1.6, 3.2):
        band = (f >= lo) & (f < 2 * lo)
        ratio = P[:, band].mean(axis=1) / spec[:, band].mean(axis=1)
        np.testing.assert_allclose(ratio, 1.0, rtol=0.15, err_msg=f"band {lo}-{2 * lo} Hz")


def test_dryden_autocorrelation_matches_the_specification(gusts):
    """R_u = sigma^2 exp(-V t / L); R_w = sigma^2 (1 - V t / (2 L)) exp(-V t / L)."""
    params, g = gusts
    for lag_s in (0.1, 0.5, 1.0):
        k = round(lag_s / DT)
        for c in (0, 2):
            x = g[:, c] - g[:, c].mean()
            r = float(np.mean(x[:-k] * x[k:]))
            s, L = params.sigma[c], params.length[c]
            a = V * lag_s / L
            want = s * s * (math.exp(-a) if c == 0 else (1 - a / 2) * math.exp(-a))
            assert r == pytest.approx(want, abs=0.06 * s * s), (c, lag_s)


def test_the_same_seed_gives_the_same_gusts():
    p = DrydenParams.low_altitude(3.0, "light")
    a = DrydenTurbulence(p, V, DT, np.random.default_rng(1)).sample(500)
    b = DrydenTurbulence(p, V, DT, np.random.default_rng(1)).sample(500)
    np.testing.assert_array_equal(a, b)


def test_jet_centreline_and_width_follow_the_published_formula():
    jet = JetModel.of(1.21 / 4, 9.81, 0.0254, 4, 0.065)
    u_h = math.sqrt(1.21 / 4 * 9.81 / (2 * 1.225 * math.pi * 0.0254**2 * 4))
    assert jet.hover_speed == pytest.approx(u_h)
    for s in (0.2, 0.5, 1.0, 2.0):
        st = s / 0.065
        assert jet.centreline(np.array([s]))[0] == pytest.approx(u_h * B_D / (st - S0))
        assert jet.half_width(np.array([s]))[0] == pytest.approx(SPREAD * (st - S0) * 0.065)
        # at the half-width the speed is half the centreline's (the profile's definition)
        b = jet.half_width(np.array([s]))[0]
        point = np.array([[b, 0.0, -s]])
        half = jet.speed_at(np.zeros(3), np.array([0.0, 0.0, -1.0]), point)[0]
        assert half == pytest.approx(0.5 * jet.centreline(np.array([s]))[0], rel=1e-9)


def test_a_generator_in_anothers_jet_loses_thrust_and_one_beside_it_does_not():
    jet = JetModel.of(1.21 / 4, 9.81, 0.0254, 4, 0.065)
    down = np.array([0.0, 0.0, -1.0])  # the jet of a generator pushing up
    below, beside = np.array([[0.0, 0.02, -0.42]]), np.array([[0.42, 0.0, 0.0]])
    assert jet.kept_thrust(jet.speed_at(np.zeros(3), down, below))[0] < 0.9
    assert jet.kept_thrust(jet.speed_at(np.zeros(3), down, beside))[0] == pytest.approx(1.0)
    # pointed away (the source tilted so its jet leaves sideways), the one below keeps it all
    away = np.array([1.0, 0.0, 0.0])
    assert jet.kept_thrust(jet.speed_at(np.zeros(3), away, below))[0] > 0.999


def test_the_compiled_jet_is_the_published_formula(rng):
    """The loop's compiled kernel gives JetModel's speeds (the formula above) at random
    points, along the jet's direction, each point outside its own group's jet."""
    jet = JetModel(7.5, 0.078)
    src = np.array([[0.0, 0.0, 0.3], [0.2, 0.0, 0.0]])
    axes = np.array([[0.0, 0.0, 1.0], [0.0, 0.6, 0.8]])  # thrust axes; the jets leave along minus
    points = rng.uniform(-0.5, 0.5, (200, 3))
    owner = np.full(200, -1, dtype=np.int64)
    owner[:20] = 1  # these feel only the first group's jet
    v = aero.jet_velocity(src, axes, np.array([7.5, 7.5]), points, owner, 0.078)
    want = np.outer(jet.speed_at(src[0], -axes[0], points), -axes[0])
    want[20:] += np.outer(jet.speed_at(src[1], -axes[1], points[20:]), -axes[1])
    np.testing.assert_allclose(v, want, rtol=1e-12, atol=1e-12)


def test_predicted_loss_is_zero_in_hover_and_positive_when_generators_stack():
    """Body level, every jet points away from the generator plane: nothing lost. Body on its
    side (the forces along +x), generator 0's jet runs through the frame into generator 2."""
    c = np.array([[0.21, 0, 0], [0, 0.21, 0], [-0.21, 0, 0], [0, -0.21, 0]], dtype=float)
    args = (0.0381, 1.225, 0.06, 0.078, 0.0)
    assert aero.predicted_loss(c, np.tile([0.0, 0.0, 3.0], 4), *args) == 0.0
    stacked = np.tile([3.0, 0.0, 0.0], 4)
    lost = aero.predicted_loss(c, stacked, *args)
    assert 0.5 < lost < 6.0
    # the gradient (forward differences, reusing all but the moved group's jets) against
    # central differences of the loss itself, there and at tilted forces nearby; abs: the
    # forward differences' truncation, half their 10 uN step times a curvature of up to ~10
    rng = np.random.default_rng(7)
    for forces in [stacked] + [stacked + rng.normal(0, 0.4, 12) for _ in range(5)]:
        g = aero.predicted_loss_gradient(c, forces, *args)
        eps = 1e-4
        for k in (0, 1, 6, 8) if forces is stacked else range(12):
            e = np.eye(12)[k] * eps
            fd = (
                aero.predicted_loss(c, forces + e, *args)
                - aero.predicted_loss(c, forces - e, *args)
            ) / (2 * eps)
            assert g[k] == pytest.approx(fd, rel=1e-3, abs=1e-4)


def test_box_drag_is_half_rho_cd_area_speed_squared():
    """Along a face normal the force is k A V^2 along the air's motion; across a rotated box
    the area is the projected one."""
    areas = aero.face_areas((0.1, 0.2, 0.3))
    np.testing.assert_allclose(areas, [0.06, 0.03, 0.02])
    k = 0.5 * 1.225 * 1.1
    f = aero.box_drag(np.array([3.0, 0.0, 0.0]), np.eye(3), areas, k)
    np.testing.assert_allclose(f, [k * 0.06 * 9.0, 0.0, 0.0])
    c, s = math.cos(0.3), math.sin(0.3)
    Rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    f = aero.box_drag(np.array([3.0, 0.0, 0.0]), Rz, areas, k)
    np.testing.assert_allclose(f[0], k * (c * 0.06 + s * 0.03) * 9.0)
