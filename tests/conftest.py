"""Shared fixtures: one compiled scene for the session, the robot's constants without MuJoCo, and a seeded
random generator.

Random configurations come from MMSIM_TEST_SEED (default 0), so a failure can be replayed. MuJoCo is
imported only by the fixtures that need it: the pure-math tests (paths, coordination, the controllers on
the `arm` fixture) run without it (tests/test_layers.py checks).
"""

from __future__ import annotations

import os
import signal

import numpy as np
import pytest

from support import PUMA

SEED = int(os.environ.get("MMSIM_TEST_SEED", "0"))


def pytest_configure(config):
    """The tests that stop a subprocess with SIGINT need it to arrive. A shell without job control starts a
    background job with SIGINT ignored, and an ignored signal stays ignored across exec: give this process
    Python's handler back, so that the subprocesses it starts get the default disposition."""
    if signal.getsignal(signal.SIGINT) == signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)


@pytest.fixture(scope="session")
def model():
    from mmsim.model.robot import load_scene

    return load_scene()


@pytest.fixture(scope="session")
def robot(model):
    from mmsim.model.robot import Robot

    return Robot.from_model(model)


@pytest.fixture(scope="session")
def arm():
    """The robot's geometry and limits as plain values (no MuJoCo); test_model checks the model agrees."""
    return PUMA


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(SEED)


def random_arm_q(rng: np.random.Generator, robot, n: int) -> np.ndarray:
    """(n, 6) joint angles uniform within the joint limits [rad]."""
    g = robot.geometry
    return rng.uniform(g.q_min, g.q_max, size=(n, 6))


def random_base_pose(rng: np.random.Generator, n: int) -> np.ndarray:
    """(n, 3) base poses: x, y in [-5, 5] m, yaw in [-pi, pi]."""
    return rng.uniform([-5.0, -5.0, -np.pi], [5.0, 5.0, np.pi], size=(n, 3))
