"""The simulator's world: downwash between generators, model mismatch, wind through drag,
faults, the named worlds, and determinism with every disturbance on."""

from __future__ import annotations

import math
from pathlib import Path

import mujoco
import numpy as np
import pytest

from uamkit.control.allocation import DownwashAwareAllocator, NullspaceAllocator, kernels
from uamkit.errors import ParameterError
from uamkit.models import aero
from uamkit.models.params import default_params
from uamkit.models.platform import default_platform, gimbal_joint_names
from uamkit.models.scene import SceneSpec
from uamkit.plan import Plan, PlanStep, Segment
from uamkit.sim.config import SimConfig
from uamkit.sim.disturbances import (
    PRESETS,
    Faults,
    Gust,
    Interaction,
    Mismatch,
    RotorFault,
    Wind,
)
from uamkit.sim.loop import Plant, Simulator, _Run
from uamkit.sim.noise import Delay
from uamkit.spatial import rpy_to_matrix

P = default_params()
PLATFORM = default_platform()
JOINTS = PLATFORM.robot_joint_names
QUIET = {k: 0.0 for k in SimConfig.__dataclass_fields__ if "noise" in k}


def _plan(duration_s: float = 1.0, move_x: float = 0.0) -> Plan:
    n = 11
    X = np.tile(np.r_[0, 0, 1.0, 0, 0, 0, 0, 0, 0, 0.00975], (n, 1))
    X[:, 0] = np.linspace(0.0, move_x, n)
    seg = Segment("move", JOINTS, X, np.linspace(0.0, duration_s, n))
    return Plan("hover", JOINTS, (PlanStep(0, "move", "goto", True, (seg,)),), {}, {}, True)


def _sim(plan: Plan | None = None, **kw) -> Simulator:
    return Simulator(PLATFORM, SceneSpec(), plan or _plan(), SimConfig(**kw))


def _pose_generators(sim: Simulator, R_WB: np.ndarray, force_world: np.ndarray) -> Plant:
    """The platform at rest with body attitude R_WB, each gimbal turned so that its generator
    pushes with ``force_world`` (N, world frame), rotors spun up to it."""
    run = sim.start()
    m, d = sim.world.model, sim.world.data
    alloc = NullspaceAllocator(P)
    f_body = np.tile(R_WB.T @ force_world, (4, 1))
    cmd = alloc.command_of(f_body)
    free = m.joint("base_link_free").qposadr[0]
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, R_WB.ravel())
    d.qpos[free : free + 3] = [0.0, 0.0, 1.0]
    d.qpos[free + 3 : free + 7] = quat
    for i in range(4):
        a, b = gimbal_joint_names(i)
        d.joint(a).qpos = cmd.alpha[i]
        d.joint(b).qpos = cmd.beta[i]
    d.act[run.env.rotors] = cmd.thrust[0] / 4
    mujoco.mj_forward(m, d)
    return run


def test_a_jet_pointed_at_another_generator_takes_its_thrust():
    """Body pitched 90 degrees, every generator pushing straight up: generator 2 stands above
    generator 0, whose rotors then lose thrust in its jet; the two beside them feel only its
    edge and the top one nothing. Level, all jets point away from the others: nothing lost anywhere."""
    sim = _sim(**QUIET)
    up = np.array([0.0, 0.0, 3.0])
    run = _pose_generators(sim, rpy_to_matrix([0.0, math.pi / 2, 0.0]), up)
    d = sim.world.data
    axes = np.array([d.site_xmat[s].reshape(3, 3)[:, 2] for s in run.env.sites[::4]])
    np.testing.assert_allclose(axes, np.tile([0, 0, 1.0], (4, 1)), atol=1e-6)  # all push up
    z = [d.site_xpos[run.env.sites[4 * i : 4 * i + 4]].mean(axis=0)[2] for i in range(4)]
    assert z[2] > z[0] + 0.4  # generator 2 above generator 0
    run.env.update(d, 0.0)
    loss = run.env.loss[:4]
    assert loss[0] > 0.1  # generator 0 is in generator 2's jet (and the frame's shadow)
    assert loss[2] == 0.0  # nothing blows on the top one
    assert loss[1] < 0.1 * loss[0] and loss[3] < 0.1 * loss[0]  # the jet's edge, beside it
    gear = sim.world.model.actuator_gear[run.env.rotors, 2]
    np.testing.assert_allclose(gear[8:12], 1.0)
    assert np.all(gear[:4] < 0.95)  # generator 0's rotors give less thrust for the same command
    # level: the jets point down, away from everything
    sim = _sim(**QUIET)
    run = _pose_generators(sim, np.eye(3), up)
    run.env.update(sim.world.data, 0.0)
    np.testing.assert_array_equal(run.env.loss[:4], 0.0)
    # interaction off: nothing lost even when stacked
    sim = _sim(interaction=Interaction(enabled=False), **QUIET)
    run = _pose_generators(sim, rpy_to_matrix([0.0, math.pi / 2, 0.0]), up)
    run.env.update(sim.world.data, 0.0)
    np.testing.assert_array_equal(run.env.loss[:4], 0.0)


def test_the_jet_on_the_frame_pushes_it_down():
    """A generator above the frame blows on it: the frame's applied force points along the
    jet (down) and is the drag of a jet of the model's speed."""
    sim = _sim(wind=Wind(drag=False), **QUIET)
    run = _pose_generators(sim, rpy_to_matrix([0.0, math.pi / 2, 0.0]), np.array([0, 0, 3.0]))
    d = sim.world.data
    run.env.update(d, 0.0)
    f = d.xfrc_applied[run.env.base, :3]
    assert f[2] < -0.05 and abs(f[0]) < 0.2 * abs(f[2]) and abs(f[1]) < 1e-9


def test_mismatch_changes_the_plant_and_not_the_controller():
    """The plant's masses, inertia, CoM, motor lag and rotor gains are drawn; the controller's
    model and the nominal parameters stay as they were; the same seed draws the same plant."""
    mm = Mismatch(0.1, 0.1, 0.01, 0.05, 0.1, 0.05, 0.05)
    sim = _sim(mismatch=mm, seed=3)
    plant = sim.plant
    assert plant.params is not P and default_params() == P  # the nominal object untouched
    assert plant.params.total_mass_kg != pytest.approx(P.total_mass_kg, rel=1e-6)
    assert 0.9 <= plant.params.frame.body.mass_kg / P.frame.body.mass_kg <= 1.1
    assert 0 < np.linalg.norm(plant.params.frame.body.com_m) <= 0.01
    assert np.all(np.abs(plant.thrust_gain - 1) <= 0.05) and np.std(plant.thrust_gain) > 0
    m = sim.world.model
    base = m.body("base_link").id
    assert m.body_mass[base] == pytest.approx(plant.params.frame.body.mass_kg)
    run = _Run(sim)
    env = run.plant.env
    np.testing.assert_allclose(m.actuator_gear[env.rotors, 2], plant.thrust_gain)
    tau = m.actuator_dynprm[env.rotors[0], 0]
    assert tau == pytest.approx(plant.params.generator.rotor_time_constant_s)
    assert tau != pytest.approx(P.generator.rotor_time_constant_s, rel=1e-9)
    # the controller keeps the nominal model
    assert run.core.flight.dynamics.platform.params == P and run.core.allocator.params == P
    assert _sim(mismatch=mm, seed=3).plant.drawn == plant.drawn
    assert _sim(mismatch=mm, seed=4).plant.drawn != plant.drawn


def _predicted_wind_tilt(wind: float, tilt: float) -> float:
    """The thrust tilt the drag model predicts for a level body in a wind along x, its
    generators (and so their drag boxes) tilted by ``tilt``: the frame, four generators and
    the arm's links, each k A V^2 with A the box's projected area."""
    air = aero.AeroParams()
    k = 0.5 * air.air_density_kg_m3 * air.drag_coefficient
    v = np.array([wind, 0.0, 0.0])
    c, s = math.cos(tilt), math.sin(tilt)
    Ry = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    force = aero.box_drag(v, np.eye(3), aero.face_areas(air.frame_box_m), k)
    force += 4 * aero.box_drag(v, Ry, aero.face_areas(air.generator_box_m), k)
    for j in P.arm.joints:
        force += aero.box_drag(v, np.eye(3), aero.face_areas(j.collision_box_m), k)
    return math.atan2(force[0], P.total_mass_kg * P.gravity_m_s2)


def test_hovering_in_constant_wind_settles_at_the_tilt_the_drag_model_predicts():
    """5 m/s wind along x, no noise, no downwash: once settled the generators' total thrust
    leans into the wind by atan(drag / weight) within 10 %, and the platform holds its point."""
    cfg = dict(QUIET, interaction=Interaction(enabled=False), wind=Wind(mean_m_s=(5.0, 0, 0)))
    r = Simulator(PLATFORM, SceneSpec(), _plan(), SimConfig(hold_s=6.0, **cfg)).run()
    assert r.stable
    L = r.log
    end = L.t > L.t[-1] - 1.0
    thrust = L.rotor_thrust[end].reshape(-1, 4, 4).sum(axis=2)
    alloc = NullspaceAllocator(P)
    tilts = []
    for T, a, b, rpy in zip(thrust, L.alpha[end], L.beta[end], L.state[end, 3:6], strict=True):
        F = kernels.generator_forces(T, a, b, alloc.Rz).sum(axis=0)
        F = rpy_to_matrix(rpy) @ F
        tilts.append(math.atan2(-F[0], F[2]))  # leaning against the wind (toward -x)
    tilt = float(np.mean(tilts))
    predicted = 0.0
    for _ in range(20):  # the generators' boxes tilt with their thrust
        predicted = _predicted_wind_tilt(5.0, predicted)
    assert predicted > math.radians(1.0)
    assert tilt == pytest.approx(predicted, rel=0.1)
    assert np.max(L.position_error[end]) < 0.02
    np.testing.assert_allclose(L.wind[end], np.tile([5.0, 0, 0], (int(end.sum()), 1)))


def test_a_stopped_rotor_is_visible_in_the_rotor_log():
    """Rotor 2 of generator 1 stops at 0.5 s: its logged thrust is zero from then on, the
    other generators keep pushing."""
    faults = Faults(rotors=(RotorFault(generator=1, rotor=2, loss=1.0, start_s=0.5),))
    r = _sim(_plan(1.5), faults=faults, **QUIET).run()
    L = r.log
    k = 4 * 1 + 2
    assert np.all(L.rotor_thrust[L.t < 0.49, k] > 0.1)
    np.testing.assert_array_equal(L.rotor_thrust[L.t > 0.52, k], 0.0)
    after = L.rotor_thrust[(L.t > 0.52) & (L.t < 0.8)].reshape(-1, 4, 4).sum(axis=2)
    assert np.all(after[:, [0, 2, 3]] > 1.0)  # the other generators still push


def test_mocap_dropouts_are_drawn_and_counted(monkeypatch):
    """A dropout rate loses frames (counted in the result); the run still flies. The remote PC
    is told which of its measurements are predictions (one a lost frame: motion capture and
    control both at 100 Hz), each the last one moved on at its velocity."""
    from uamkit.sim.core import ControlCore

    seen = []
    step = ControlCore.step
    monkeypatch.setattr(ControlCore, "step", lambda c, m, *a: seen.append(m) or step(c, m, *a))
    r = _sim(faults=Faults(mocap_dropout_rate=0.1, mocap_dropout_frames=3.0)).run()
    assert r.stable and r.realized["mocap_frames_lost"] > 10
    lost = [k for k, m in enumerate(seen) if not m.fresh]
    assert 10 < len(lost) <= r.realized["mocap_frames_lost"]
    for k in lost:
        before, m = seen[k - 1], seen[k]
        np.testing.assert_allclose(m.p, before.p + 0.01 * before.v, atol=1e-12)
        np.testing.assert_array_equal(m.v, before.v)
    seen.clear()
    assert _sim().run().realized["mocap_frames_lost"] == 0
    assert seen and all(m.fresh for m in seen)


def test_delay_jitter_keeps_the_newest_command():
    """Each message arrives between the delay and the delay plus the jitter, in whole steps;
    one overtaken by a newer message is never delivered after it."""
    q = Delay(20, -1, jitter=10, step=2, rng=np.random.default_rng(0))
    got = []
    for tick in range(0, 400, 2):
        if tick % 10 == 0:
            q.send(tick, tick)
        got.append((tick, q.receive(tick)))
    sent = [v for _, v in got if v >= 0]
    assert sent == sorted(sent)  # never older after newer
    for tick, v in got:
        if v >= 0:
            assert tick - v >= 20  # nothing before the delay
    ages = [tick - v for tick, v in got if v >= 0]
    assert max(ages) <= 20 + 10 + 10  # the jitter, plus the wait for the next message


def test_same_seed_same_run_with_every_disturbance_on():
    """The severe world (mismatch, turbulence, a gust, a rotor fault, dropouts, jitter,
    downwash): the same seed gives the same log, another seed another."""
    plan = _plan(2.0, 0.3)
    a = Simulator(PLATFORM, SceneSpec(), plan, SimConfig.preset("severe", seed=2)).run()
    b = Simulator(PLATFORM, SceneSpec(), plan, SimConfig.preset("severe", seed=2)).run()
    c = Simulator(PLATFORM, SceneSpec(), plan, SimConfig.preset("severe", seed=5)).run()
    for name in ("state", "rotor_thrust", "wind", "interference_loss"):
        np.testing.assert_array_equal(getattr(a.log, name), getattr(b.log, name))
    assert a.realized == b.realized
    assert not np.array_equal(a.log.wind, c.log.wind)
    assert np.std(a.log.wind[:, 1]) > 0.1  # turbulence across the mean wind


def test_presets_hold_what_they_say():
    """ideal: no noise, delay or downwash; paper: the defaults; moderate and severe mismatch,
    wind and faults; an unknown name is refused with the list."""
    ideal = SimConfig.preset("ideal")
    assert (
        ideal.delay_s == 0 and not ideal.interaction.enabled and ideal.mocap_position_noise_m == 0
    )
    assert SimConfig.preset("paper") == SimConfig()
    mod = SimConfig.preset("moderate")
    assert mod.mismatch.mass == 0.10 and mod.mismatch.com_offset_m == 0.01
    assert mod.mismatch.thrust_coefficient == 0.05 and mod.wind.mean_m_s == (2.0, 0.0, 0.0)
    assert mod.wind.turbulent
    severe = SimConfig.preset("severe")
    assert severe.faults.rotors and severe.wind.gusts
    turbulent = SimConfig.preset("turbulent")  # moderate, with the specification's turbulence
    assert turbulent.mismatch == mod.mismatch and turbulent.faults == mod.faults
    assert turbulent.wind.mean_m_s == mod.wind.mean_m_s
    sigma_u = turbulent.wind.dryden().sigma[0]
    assert sigma_u == pytest.approx(3.05, abs=0.01) and mod.wind.dryden().sigma[0] < 1.1
    assert set(PRESETS) == {"ideal", "paper", "moderate", "turbulent", "severe"}
    with pytest.raises(ParameterError, match="ideal, paper, moderate, turbulent, severe"):
        SimConfig.preset("storm")


def test_disturbance_tables_are_validated():
    with pytest.raises(ParameterError, match="turbulence"):
        Wind(turbulence="gale")
    with pytest.raises(ParameterError, match="turbulence_w20_m_s"):
        Wind(turbulence="light", turbulence_w20_m_s=3.0)
    with pytest.raises(ParameterError, match="loss"):
        RotorFault(0, 0, 1.5)
    with pytest.raises(ParameterError, match="generator"):
        RotorFault(4, 0, 0.5)
    with pytest.raises(ParameterError, match="mass"):
        Mismatch(mass=float("nan"))
    g = Gust(1.0, 2.0, (0.0, 3.0, 0.0))
    np.testing.assert_allclose(g.at(2.0), [0, 3.0, 0])
    np.testing.assert_allclose(g.at(0.5), 0.0)


def test_scenario_sim_tables_and_preset(tmp_path):
    """[sim] takes a preset and nested tables over it; a bad key names its path."""
    from uamkit.errors import ScenarioError
    from uamkit.scenario import load_scenario

    base = (load_scenario("lightbulb").path).read_text()
    good = tmp_path / "w.toml"
    good.write_text(
        base.replace("[sim]", '[sim]\npreset = "moderate"\n', 1)
        if "[sim]" in base
        else base + '\n[sim]\npreset = "moderate"\n[sim.wind]\nmean_m_s = [0.0, 1.0, 0.0]\n'
    )
    cfg = load_scenario(good).sim
    assert cfg.mismatch.mass == 0.10  # the preset's
    bad = tmp_path / "bad.toml"
    bad.write_text(base + '\n[sim.wind]\nturbulance = "light"\n')
    with pytest.raises(ScenarioError, match=r"sim\.wind\.turbulance"):
        load_scenario(bad)
    bad.write_text(base + '\n[sim]\npreset = "storm"\n')
    with pytest.raises(ScenarioError, match=r"sim\.preset.*ideal, paper"):
        load_scenario(bad)


def test_downwash_aware_allocation_loses_less_to_the_jets():
    """Body pitched 85 degrees (generators nearly stacked): at the same exact wrench the
    downwash-aware allocation's forces lose less thrust in the model than the nullspace
    allocation's, after both settle."""
    aware, plain = DownwashAwareAllocator(P), NullspaceAllocator(P)
    R = rpy_to_matrix([0.0, math.radians(85.0), 0.3])
    u = np.r_[R.T @ np.array([0.0, 0.0, P.total_mass_kg * P.gravity_m_s2]), np.zeros(3)]
    for _ in range(400):
        ra, rp = aware.allocate(u, 0.01), plain.allocate(u, 0.01)
    np.testing.assert_allclose(ra.wrench, u, atol=1e-6)
    np.testing.assert_allclose(rp.wrench, u, atol=1e-6)
    la, lp = aware.predicted_loss(ra.forces), aware.predicted_loss(rp.forces)
    assert lp > 0.3 and la < 0.6 * lp


def test_downwash_aware_allocation_passes_90_degrees_smoothly():
    """Pitching slowly from level to 110 degrees (the generators come to stand above one
    another and part again), the downwash-aware allocation keeps the wrench, and no
    generator's thrust jumps or drops out (its cost is smooth at the jets' edges)."""
    aware = DownwashAwareAllocator(P)
    weight = P.total_mass_kg * P.gravity_m_s2
    prev = aware.previous.thrust.copy()
    worst_step, lowest, errors = 0.0, np.inf, []
    for k in range(1100):
        R = rpy_to_matrix([0.0, math.radians(110.0) * min(1.0, k / 1000), 0.2])
        u = np.r_[R.T @ np.array([0.0, 0.0, weight]), np.zeros(3)]
        r = aware.allocate(u, 0.01)
        T = r.command.thrust
        worst_step = max(worst_step, float(np.max(np.abs(T - prev))))
        lowest = min(lowest, float(T.min()))
        errors.append(r.residual)
        prev = T
    assert np.median(errors) < 1e-6 and max(errors) < 0.05 * weight
    assert worst_step < 0.3  # N per 10 ms call
    assert lowest > 0.5


def test_world_flags_go_over_the_scenario_and_bad_ones_exit_2(tmp_path, capsys):
    """--preset, --wind, --turbulence, --no-downwash, --rotor-fault and --mocap-dropout land in
    the settings (--world is the preset's old name); the flags are the disturbance settings'
    own (their checks, their docs); a malformed one is refused with its name and what is
    valid, exit 2, before anything is written."""
    from uamkit.cli.main import build_parser, main
    from uamkit.cli.simulate import sim_config
    from uamkit.scenario import load_scenario

    scenario = load_scenario("lightbulb")
    flags = ["--preset", "moderate", "--wind", "0,1.5,0", "--turbulence", "light"]
    flags += ["--no-downwash", "--rotor-fault", "1,2,1.0,4.0", "--mocap-dropout", "0.05"]
    args = build_parser().parse_args(["run", "lightbulb", "--out", "o", *flags])
    cfg = sim_config(args, scenario)
    assert cfg.mismatch.mass == 0.10  # the named world's
    assert cfg.wind.mean_m_s == (0.0, 1.5, 0.0) and cfg.wind.turbulence == "light"
    assert not cfg.interaction.enabled and cfg.faults.mocap_dropout_rate == 0.05
    assert cfg.faults.rotors == (RotorFault(1, 2, 1.0, 4.0),)
    plain = sim_config(build_parser().parse_args(["run", "lightbulb", "--out", "o"]), scenario)
    assert plain == scenario.sim  # no flag: the scenario's own
    help_text = build_parser()._subparsers._group_actions[0].choices["run"].format_help()
    assert "the mean wind, world frame, comma-separated (m/s" in " ".join(help_text.split())
    for flag in ("--preset", "--world"):
        parsed = build_parser().parse_args(["run", "lightbulb", "--out", "o", flag, "severe"])
        assert parsed.preset == "severe"
    out = tmp_path / "o"
    for bad, needle in (
        (["--wind", "1,2"], "--wind: got '1,2', expected a list of 3 numbers, each in [-30, 30]"),
        (["--wind", "1,a,2"], "--wind: got '1,a,2', expected a list of 3 numbers"),
        (["--rotor-fault", "0,7,0.5"], "--rotor-fault: 0,7,0.5: rotor: got '7', expected an integer in [0, 3]"),
        (["--rotor-fault", "0,1"], "--rotor-fault: got '0,1', expected GENERATOR,ROTOR,LOSS[,START_S]"),
        (["--mocap-dropout", "0.9"], "--mocap-dropout: got '0.9', expected a number in [0, 0.5]"),
    ):  # fmt: skip
        with pytest.raises(SystemExit) as exit_:
            main(["run", "lightbulb", "--out", str(out), *bad])
        assert exit_.value.code == 2
        err = capsys.readouterr().err
        assert needle in err and "Traceback" not in err
        assert not out.exists()


def test_bench_allocation_reports_every_allocator(capsys):
    """`uamkit bench allocation`: the keys the benchmark promises, per allocator and task, on
    one task and seed (the full benchmark is seeds 0-5 on three tasks); bad counts exit 2."""
    from uamkit.bench.allocation import format_allocation_benchmark, run_allocation_benchmark
    from uamkit.cli.main import main

    r = run_allocation_benchmark(1, "paper", tasks=("lightbulb",))
    assert set(r["allocators"]) == {"nullspace", "downwash", "pseudoinverse"}
    for entry in (r["allocators"][a]["lightbulb"] for a in r["allocators"]):
        keys = {"successes", "runs", "position_rmse_m", "attitude_rmse_deg"}
        assert keys | {"interference_loss_mean", "us_per_call"} <= set(entry)
        assert entry["runs"] == 1 and entry["us_per_call"] > 0
    assert r["allocators"]["downwash"]["lightbulb"]["successes"] == 1
    assert r["lowest_interference"]["lightbulb"] == "downwash"
    assert "lowest interference loss: lightbulb: downwash" in format_allocation_benchmark(r)
    assert main(["bench", "allocation", "--seeds", "0"]) == 2
    assert "--seeds" in capsys.readouterr().err
    assert main(["bench", "allocation", "--allocators", "downwash,magic"]) == 2
    assert "magic" in capsys.readouterr().err


def test_the_kernels_entry_points_fly_what_numba_dispatch_flies(tmp_path):
    """The loop calls its kernels' compiled entry points, past numba's type checks; flown with
    the dispatcher instead (UAMKIT_KERNEL_DISPATCH=1: a wrong argument type would be refused),
    the severe world's run (every disturbance on) ends in the same state to the bit."""
    import os
    import subprocess
    import sys

    code = (
        "import numpy as np, sys; sys.path.insert(0, 'tests'); import test_world as w\n"
        "from uamkit.sim.config import SimConfig\n"
        "r = w.Simulator(w.PLATFORM, w.SceneSpec(), w._plan(2.0, 0.3),"
        " SimConfig.preset('severe', seed=2)).run()\n"
        "np.save(sys.argv[1], r.final_qpos)\n"
    )
    out = tmp_path / "qpos.npy"
    env = {**os.environ, "UAMKIT_KERNEL_DISPATCH": "1", "MUJOCO_GL": "egl"}
    root = Path(__file__).resolve().parents[1]
    done = subprocess.run(
        [sys.executable, "-c", code, str(out)], cwd=root, env=env, capture_output=True, text=True
    )
    assert done.returncode == 0, done.stderr[-2000:]
    here = Simulator(PLATFORM, SceneSpec(), _plan(2.0, 0.3), SimConfig.preset("severe", seed=2))
    np.testing.assert_array_equal(np.load(out), here.run().final_qpos)
