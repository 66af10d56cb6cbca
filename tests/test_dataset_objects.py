"""Other people's objects as they publish them: a cabinet written as articulated-object
datasets write them (``uamkit.bench.dataset_cabinet``: package:// paths to meshes lying beside
the URDF, a link and a joint of one name, a concave carcass mesh, a thin bar handle 15 mm
beside a wall, the door overlapping the carcass at rest, no inertias) loads, keeps its
geometry within the bound, stays still in the simulator, plans with the default safety
distance and flies: open, let go, grasp again, close."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest

from uamkit.bench import dataset_cabinet as dc
from uamkit.models import meshes
from uamkit.models.affordances import load_object
from uamkit.pipeline import plan_task, simulate_plan
from uamkit.planning.problem import PlannerOptions
from uamkit.scenario import load_scenario


@pytest.fixture(scope="module")
def task(tmp_path_factory) -> Path:
    return dc.write_task(tmp_path_factory.mktemp("dataset"))


@pytest.fixture(scope="module")
def planned(task: Path):
    """The five-step task on the published cabinet, planned once."""
    scenario = load_scenario(task)
    return scenario, plan_task(scenario)


DEEP_M = 0.02  # the simulator's tests: the door 2 cm into the carcass at rest


@pytest.fixture(scope="module")
def deep(planned, tmp_path_factory):
    """The same cabinet with its door 2 cm into the carcass, and the plan above (the world
    is built from the plan's initial states, which the two share)."""
    scenario = load_scenario(dc.write_task(tmp_path_factory.mktemp("deep"), overlap_m=DEEP_M))
    return scenario, planned[1]


def test_the_published_model_loads_as_it_is(task: Path) -> None:
    urdf = task.parent / "cabinet_7" / "mobility.urdf"
    tree, affordances, notes = load_object(urdf)
    # package://PKG/assets/interactive/cabinet_7/carcass.obj: found beside the URDF
    name = "package://PKG/assets/interactive/cabinet_7/carcass.obj"
    path, how = meshes.FOUND[(str(urdf.parent), name)]
    assert (
        path == (urdf.parent / "carcass.obj").resolve() and how == "the file name beside the URDF"
    )
    # a link and a joint both called "door"; the grasp frame added from the sidecar
    assert "door" in tree.link_names and "door" in [j.name for j in tree.joints]
    assert "handle_grasp" in tree.link_names and "handle_grasp" in affordances.grasps
    # no inertia in the URDF: from the shapes at the default density
    door = tree.link("door").inertial
    t, w, h = dc.PANEL
    handle = dc.HANDLE_WIDTH_M**2 * (
        dc.HANDLE_LENGTH_M + 2 * (dc.HANDLE_PROUD_M - dc.HANDLE_WIDTH_M)
    )
    assert door is not None
    assert door.mass == pytest.approx(600.0 * (t * w * h + handle), rel=1e-6)
    assert np.all(np.linalg.eigvalsh(door.inertia) > 0)
    assert any("link 'door' has no mass" in n and "600 kg/m^3" in n for n in notes)


def test_every_mesh_is_within_the_bound_and_the_handle_is_its_own_part(task: Path) -> None:
    load_object(task.parent / "cabinet_7" / "mobility.urdf")
    ours = {
        Path(p).name: d for (p, _s, _b), d in meshes.DECOMPOSED.items() if str(task.parent) in p
    }
    assert set(ours) == {"carcass.obj", "door.obj"}
    for d in ours.values():
        assert d.error_m <= meshes.ERROR_M
    door = ours["door.obj"]
    assert len(door.parts) == 4  # the panel, the bar, its two posts
    import trimesh

    widths = sorted(min(trimesh.load(p).extents) for p in door.parts)
    assert widths[0] == pytest.approx(dc.HANDLE_WIDTH_M, abs=1e-6)  # the bar is not in the panel


def test_a_coarser_bound_in_the_sidecar_gives_fewer_parts(tmp_path: Path) -> None:
    urdf = dc.write(tmp_path / "cabinet_7")
    side = urdf.with_name("mobility.uamkit.toml")
    side.write_text(side.read_text() + "\n[collision]\nerror_m = 0.01\n")
    load_object(urdf)
    d = next(
        d for (p, _s, b), d in meshes.DECOMPOSED.items() if str(tmp_path) in p and "carcass" in p
    )
    assert d.bound_m == 0.01 and d.error_m <= 0.01
    fine = next(
        d for (p, _s, b), d in meshes.DECOMPOSED.items() if "carcass" in p and b == meshes.ERROR_M
    )
    assert len(d.parts) < len(fine.parts)


def _world(planned, exclude: bool, monkeypatch: pytest.MonkeyPatch):
    from uamkit.models.platform import default_platform
    from uamkit.sim import world as sim_world

    scenario, task_plan = planned
    plan = task_plan.plan
    if not exclude:
        monkeypatch.setattr(sim_world, "exclude_touching_parts", lambda *a: 0)
    return sim_world.build_world(default_platform().params, scenario.world, plan, 1000)


def _door_after(w, door: float, steps: int = 500) -> float:
    m, d = w.model, w.data
    adr = m.jnt_qposadr[m.joint("cabinet__door").id]
    d.qpos[adr] = door
    for _ in range(steps):
        mujoco.mj_step(m, d)
    return float(d.qpos[adr])


@pytest.mark.parametrize("door", [0.0, -0.4, -0.8, -1.2, -1.57])
def test_parts_that_overlap_at_rest_stay_still_at_every_joint_value(deep, door: float) -> None:
    """The door overlaps the carcass by 2 cm at rest: with the exclusion the simulator
    writes, it stays where it is put, closed or open."""
    w = _world(deep, exclude=True, monkeypatch=pytest.MonkeyPatch())
    assert [(e.bodyname1, e.bodyname2) for e in w.spec.excludes] == [
        ("cabinet__carcass", "cabinet__door")
    ]
    assert abs(_door_after(w, door) - door) < 1e-3


def _contacts(w) -> list[float]:
    """The depths of the contacts between the door and the carcass."""
    m, d = w.model, w.data
    mujoco.mj_forward(m, d)
    out = []
    for c in d.contact[: d.ncon]:
        names = {m.body(m.geom_bodyid[g]).name for g in (c.geom1, c.geom2)}
        if names == {"cabinet__carcass", "cabinet__door"}:
            out.append(float(c.dist))
    return out


def test_without_the_exclusion_the_overlapping_parts_collide(deep, monkeypatch) -> None:
    """What the exclusion removes: at rest the door's shapes are 15 mm into the carcass's
    walls (their thickness), contacts MuJoCo would push apart (and does: the door creeps off
    its closed value)."""
    assert _contacts(_world(deep, exclude=True, monkeypatch=monkeypatch)) == []
    w = _world(deep, exclude=False, monkeypatch=monkeypatch)
    depths = _contacts(w)
    assert depths and min(depths) < -0.01
    assert abs(_door_after(w, 0.0)) > 1e-3


def test_the_planner_never_checks_one_objects_links_against_each_other(task: Path) -> None:
    from uamkit.models.platform import default_platform
    from uamkit.vkc.chain import build_vkc, geometry_link

    scenario = load_scenario(task)
    vkc = build_vkc(
        default_platform(), objects=list(scenario.objects), obstacles=scenario.world.obstacles
    )
    links = [geometry_link(vkc.model, g) for g in vkc.collision.geometryObjects]
    for p in vkc.collision.collisionPairs:
        a, b = links[p.first], links[p.second]
        assert not (a.startswith("cabinet__") and b.startswith("cabinet__")), (a, b)


def test_the_published_cabinet_plans_with_the_default_safety_distance_and_flies(planned) -> None:
    scenario, plan = planned
    assert scenario.steps[0].planner.safety_distance_m == PlannerOptions().safety_distance_m
    assert plan.success, plan.failed_step and plan.failed_step.error
    flight = simulate_plan(plan, scenario)
    assert flight.success, flight.summary["task_checks"]


def test_the_model_view_says_what_was_done_and_draws_the_parts(
    task: Path, tmp_path: Path, capsys
) -> None:
    from uamkit.cli.main import main

    urdf = task.parent / "cabinet_7" / "mobility.urdf"
    assert main(["model", "--object", str(urdf), "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "(the file name beside the URDF)" in out
    assert "collision carcass.obj" in out and "within the 2.0 mm bound" in out
    assert "link 'door' has no mass in the URDF" in out
    import matplotlib.image

    picture = matplotlib.image.imread(tmp_path / "collision_parts.png")
    assert picture.shape[0] > 300 and picture[..., :3].std() > 0.05  # not blank
    assert main(["model", "--out", str(tmp_path)]) == 2  # --out goes with --object
    assert main(["model", "--object", str(tmp_path / "none.urdf")]) == 2
