"""Shared fixtures: one compiled scene for the session and a seeded random generator.

Random configurations come from MMSIM_TEST_SEED (default 0), so a failure can be replayed.
"""

from __future__ import annotations

import os

import mujoco
import numpy as np
import pytest

from mmsim.model.robot import Robot, load_scene

SEED = int(os.environ.get("MMSIM_TEST_SEED", "0"))


@pytest.fixture(scope="session")
def model() -> mujoco.MjModel:
    return load_scene()


@pytest.fixture(scope="session")
def robot(model: mujoco.MjModel) -> Robot:
    return Robot.from_model(model)


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(SEED)


def random_arm_q(rng: np.random.Generator, robot: Robot, n: int) -> np.ndarray:
    """(n, 6) joint angles uniform within the joint limits [rad]."""
    g = robot.geometry
    return rng.uniform(g.q_min, g.q_max, size=(n, 6))


def random_base_pose(rng: np.random.Generator, n: int) -> np.ndarray:
    """(n, 3) base poses: x, y in [-5, 5] m, yaw in [-pi, pi]."""
    return rng.uniform([-5.0, -5.0, -np.pi], [5.0, 5.0, np.pi], size=(n, 3))
