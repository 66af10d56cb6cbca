"""Shared fixtures: the default platform built once, seeded generators."""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # offscreen rendering on the CPU, before mujoco loads

import numpy as np
import pytest

from uamkit.models.platform import PlatformModel, default_platform


@pytest.fixture(scope="session")
def platform() -> PlatformModel:
    """The paper's UAM, generated from the shipped parameters."""
    return default_platform()


@pytest.fixture
def rng() -> np.random.Generator:
    """A seeded generator: every random test is reproducible."""
    return np.random.default_rng(20231001)


def random_arm(platform: PlatformModel, rng: np.random.Generator) -> np.ndarray:
    """A uniformly random q_M inside the joint limits."""
    m = platform.model
    idx = platform.arm_q_indices()
    return rng.uniform(m.lowerPositionLimit[idx], m.upperPositionLimit[idx])


@pytest.fixture(scope="session")
def shipped() -> dict:
    """Each shipped task planned and flown once (with its scenario's simulation settings):
    task name -> (task plan, simulator result, the ``sim`` entry of summary.json)."""
    from golden import TASKS, plan_and_fly

    return {task: plan_and_fly(task) for task in TASKS}
