"""The TrajOpt peer benchmark: the CLI without the extra, and (where tesseract-robotics 0.5.1 is
importable) the exported chain and terms as TrajOpt sees them."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import uamkit.peer.trajopt as peer_mod
from uamkit.bench.problems import drawer_problem, with_waypoints
from uamkit.cli.main import main
from uamkit.planning.problem import PlannerOptions
from uamkit.planning.solver import initial_trajectory

needs_trajopt = pytest.mark.skipif(
    not peer_mod.trajopt_available(), reason="tesseract-robotics (the [peer] extra) not installed"
)


def test_peer_benchmark_without_the_extra_says_how_to_install(monkeypatch, capsys):
    monkeypatch.setattr(peer_mod, "trajopt_available", lambda: False)
    code = main(["bench", "planning", "--peer", "trajopt", "--repeats", "1", "--scaling", ""])
    err = capsys.readouterr().err
    assert code == 2
    assert "tesseract-robotics==0.5.1" in err and "pip install" in err


def test_peer_options_are_validated(capsys):
    assert main(["bench", "planning", "--safety-distance", "0.01", "--scaling", ""]) == 2
    assert "--peer" in capsys.readouterr().err
    assert main(["bench", "planning", "--peer", "trajopt", "--safety-distance", "-1"]) == 2
    assert "--safety-distance" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["bench", "planning", "--peer", "ompl"])


def _small_drawer():
    return drawer_problem(with_waypoints(PlannerOptions(), 12))


@needs_trajopt
def test_trajopt_sees_the_same_chain():
    """At seeded states, every link tesseract places is where Pinocchio puts that link, and the
    chain-closure and goal frames TrajOpt is given land on our frames."""
    problem = _small_drawer()
    peer = peer_mod.TrajOptPeer(problem)
    vkc = problem.vkc
    model, data = vkc.model, vkc.model.createData()
    body = {
        model.frames[k].name: k
        for k in range(model.nframes)
        if model.frames[k].type == pin.FrameType.BODY
    }
    rng = np.random.default_rng(3)
    lo, hi = vkc.lower, vkc.upper
    for _ in range(5):
        q = problem.start.copy()
        k = peer.index
        q[k] = np.clip(q[k] + rng.uniform(-0.3, 0.3, len(k)), lo[k], hi[k])
        peer.env.setState(list(peer.joint_names), q[k])
        state = peer.env.getState()  # keep it alive: link_transforms points into it
        links = state.link_transforms
        pin.framesForwardKinematics(model, data, q)
        checked = 0
        for name in peer.env.getLinkNames():
            if name in body:
                T = np.asarray(links[name].matrix())
                np.testing.assert_allclose(T, data.oMf[body[name]].homogeneous, atol=1e-9)
                checked += 1
        assert checked > 30
        for fid, _ in vkc.chain_constraints:
            link, offset = peer._link_frame(model.frames[fid].name)
            T = np.asarray(links[link].matrix()) @ offset.homogeneous
            np.testing.assert_allclose(T, data.oMf[fid].homogeneous, atol=1e-9)


@needs_trajopt
def test_trajopt_result_is_judged_by_our_verifier():
    """Both planners solve the small drawer problem; TrajOpt's trajectory starts at our start,
    keeps the gripper where it was and is checked by the same dense verifier."""
    from uamkit.bench.peer import compare

    problem = _small_drawer()
    row = compare(problem, 2, {})
    assert row["ours"]["success"]
    assert row["trajopt"]["success"], row["trajopt"]["worst"]
    assert row["trajopt"]["max_penetration_m"] == 0.0
    assert row["speedup"] > 0
    peer = peer_mod.TrajOptPeer(problem)
    res = peer.solve(initial_trajectory(problem))
    np.testing.assert_allclose(res.trajectory[0], problem.start, atol=1e-9)
    g = problem.vkc.index("gripper")
    np.testing.assert_allclose(res.trajectory[:, g], problem.start[g])
    assert res.iterations is not None and res.iterations >= 1
    assert res.max_violation < 1e-3
